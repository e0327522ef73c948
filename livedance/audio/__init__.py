"""Audio in: sources (live device, file, demo generator) behind one interface, at the
engine rate, mono float32, read in hops. The audio sample counter is the master clock."""
