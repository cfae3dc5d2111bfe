"""Controllers of the amplifier, registered by name in :mod:`amplifier.controllers.registry`."""
