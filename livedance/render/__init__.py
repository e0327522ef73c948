"""The stage renderer: the dancer drawn with moderngl, in a projection window or offscreen."""
