"""The battery a simulated vehicle reports: energy drawn by its physics, as MAVLink sees it.

The physics integrates the energy used (J); the battery turns it into the remaining charge, a
resting voltage that falls with it (linear between full and empty cell voltages, scaled to the
full voltage ``SIM_BATT_VOLTAGE`` when that is set, as real SITL's battery is), a current
(power / voltage) and the charge consumed (mAh).  A *failure* (fault switch) makes the battery
report critical at once: voltage at the empty level, 0 % remaining, fault bits set.
"""

from __future__ import annotations

from dataclasses import dataclass

CELL_FULL_V = 4.2
CELL_EMPTY_V = 3.3
CELL_NOMINAL_V = 3.7
CRITICAL_PCT = 10.0


@dataclass
class Battery:
    capacity_mah: float
    cells: int
    failed: bool = False
    energy_used_j: float = 0.0
    power_w: float = 0.0
    full_v: float | None = None  # SIM_BATT_VOLTAGE: the full pack's voltage (None: cells x 4.2)

    @property
    def capacity_j(self) -> float:
        return self.capacity_mah / 1000.0 * 3600.0 * CELL_NOMINAL_V * self.cells

    def update(self, energy_used_j: float, power_w: float) -> None:
        self.energy_used_j = energy_used_j
        self.power_w = power_w

    @property
    def remaining_pct(self) -> float:
        if self.failed:
            return 0.0
        return max(0.0, 100.0 * (1.0 - self.energy_used_j / self.capacity_j))

    @property
    def voltage_v(self) -> float:
        frac = self.remaining_pct / 100.0
        scale = 1.0 if self.full_v is None else self.full_v / (self.cells * CELL_FULL_V)
        return scale * self.cells * (CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * frac)

    @property
    def current_a(self) -> float:
        return 0.0 if self.failed else self.power_w / max(self.voltage_v, 1.0)

    @property
    def consumed_mah(self) -> float:
        return self.energy_used_j / (CELL_NOMINAL_V * self.cells) / 3.6

    @property
    def critical(self) -> bool:
        return self.failed or self.remaining_pct <= CRITICAL_PCT
