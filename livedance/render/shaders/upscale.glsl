// Upscale: the stage drawn at a lower render scale (the window's frame budget), stretched
// over the window with bilinear filtering.
#if defined VERTEX_SHADER
in vec2 in_corner;  // 0..1 quad corner
out vec2 v_uv;

void main() {
    v_uv = in_corner;
    gl_Position = vec4(in_corner * 2.0 - 1.0, 0.0, 1.0);
}
#elif defined FRAGMENT_SHADER
in vec2 v_uv;
uniform sampler2D u_image;
out vec4 f_color;

void main() {
    f_color = vec4(texture(u_image, v_uv).rgb, 1.0);
}
#endif
