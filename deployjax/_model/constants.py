"""Physical constants."""

#: Standard gravity g0 (m/s^2). Used to turn specific impulse (s) into exhaust
#: velocity, whatever the planet.
STANDARD_GRAVITY = 9.80665
