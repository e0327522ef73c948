// Floor decals, one instanced quad each: soft contact shadows under the feet, hands, pelvis
// and head (u_mode 0, blended to darken), and the ring that expands from the dancer on a
// beat (u_mode 1, additive). Small quads keep the cost to the pixels they cover.
#if defined VERTEX_SHADER
in vec2 in_corner;  // -1..1
in vec4 in_decal;   // instance: x, z, radius, strength
#include "stage.glsl"
out vec2 v_local;
out float v_strength;

void main() {
    v_local = in_corner;
    v_strength = in_decal.w;
    vec2 xz = in_decal.xy + in_corner * in_decal.z;
    gl_Position = stage_position(vec3(xz.x, 0.001, xz.y));
}
#elif defined FRAGMENT_SHADER
uniform float u_dimmer;  // master dimmer 0..1
in vec2 v_local;
in float v_strength;
uniform int u_mode;
uniform float u_ring_width;  // ring width as a fraction of its radius
uniform vec3 u_rim;
out vec4 f_color;

void main() {
    float r = length(v_local);
    if (u_mode == 0) {
        float a = (1.0 - smoothstep(0.0, 1.0, r)) * v_strength;
        f_color = vec4(0.0, 0.0, 0.0, a);
    } else {
        float fw = max(fwidth(r), 1e-4);
        float ring = 1.0 - min(abs(r - (1.0 - u_ring_width)) / (fw * 1.5 + u_ring_width), 1.0);
        f_color = vec4(u_rim * ring * v_strength * u_dimmer, 1.0);
    }
}
#endif
