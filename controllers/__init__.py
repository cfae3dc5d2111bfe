"""Controllers of the amplifier, registered by name in :mod:`controllers.registry`."""
