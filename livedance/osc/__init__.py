"""OSC out (pose stream and events, several targets and profiles) and control in."""
