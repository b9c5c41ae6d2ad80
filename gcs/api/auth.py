"""The operator's bearer token: generated or given, compared in constant time, never logged.

Writes always need ``Authorization: Bearer <token>``; reads need it only when the settings say
so (by default: when the server is bound to anything but loopback).  A missing or wrong token
is a 401 problem with ``WWW-Authenticate: Bearer``.  The token lives in a
:class:`~pydantic.SecretStr`, so ``repr`` and logs show ``**********``.
"""

from __future__ import annotations

import hmac
import secrets

from fastapi import HTTPException
from pydantic import SecretStr

TOKEN_BYTES = 24


def generate_token() -> SecretStr:
    return SecretStr(secrets.token_urlsafe(TOKEN_BYTES))


class TokenCheck:
    def __init__(self, token: SecretStr) -> None:
        if len(token.get_secret_value()) < 8:
            raise ValueError("the operator token (GCS_API_TOKEN) needs at least 8 characters")
        self._token = token.get_secret_value().encode()

    def matches(self, presented: str | None) -> bool:
        if presented is None:
            return False
        return hmac.compare_digest(presented.encode(), self._token)

    def check(self, presented: str | None) -> None:
        """Raise 401 unless ``presented`` (the bearer credentials, if any) is the token."""
        if not presented:
            raise HTTPException(401, "this needs the operator's token: send the header "
                                     "'Authorization: Bearer <token>' (printed by gcs serve)")
        if not self.matches(presented):
            raise HTTPException(401, "the operator token is wrong; use the one gcs serve printed "
                                     "(or GCS_API_TOKEN)")
