"""Show control: the parameters and actions that OSC and MIDI can drive, and MIDI input."""
