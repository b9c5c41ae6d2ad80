"""One router per resource; each route validates, calls the station's facade, shapes the answer."""
