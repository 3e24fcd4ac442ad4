"""Physical constants shared by every layer (estimation, vision, pipeline): defined once, here."""

GRAVITY = 9.80665  # m/s^2, standard gravity (also the unit "g" of load factors)
