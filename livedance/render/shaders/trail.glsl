// Motion trails: camera-facing ribbons behind the hands and feet, fading with age.
#if defined VERTEX_SHADER
in vec3 in_pos;
in float in_alpha;
#include "stage.glsl"
out float v_alpha;

void main() {
    v_alpha = in_alpha;
    gl_Position = stage_position(in_pos);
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
