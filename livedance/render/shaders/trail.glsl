// Motion trails: camera-facing ribbons behind the hands and feet, fading with age.
#if defined VERTEX_SHADER
in vec3 in_pos;
in float in_alpha;
uniform mat4 u_view_proj;
uniform mat4 u_warp;  // keystone: a projective warp of clip space (identity when off)
out float v_alpha;

void main() {
    v_alpha = in_alpha;
    vec4 clip = u_view_proj * vec4(in_pos, 1.0);
    // Clip to the unwarped frame so nothing outside the camera's view shows inside the
    // corner-pinned quad.
    gl_ClipDistance[0] = clip.w + clip.x;
    gl_ClipDistance[1] = clip.w - clip.x;
    gl_ClipDistance[2] = clip.w + clip.y;
    gl_ClipDistance[3] = clip.w - clip.y;
    gl_Position = u_warp * clip;
}
#elif defined FRAGMENT_SHADER
uniform float u_dimmer;  // master dimmer 0..1
in float v_alpha;
uniform vec3 u_rim;
out vec4 f_color;

void main() {
    f_color = vec4(u_rim * v_alpha * u_dimmer, v_alpha);
}
#endif
