// The stage floor: an anti-aliased grid that fades with distance and a faint glow under
// each dancer (shadows and the beat ring are decals drawn on top: decal.glsl).
#if defined VERTEX_SHADER
in vec2 in_xz;
#include "stage.glsl"
uniform vec2 u_centre;
uniform float u_extent;
out vec2 v_xz;

void main() {
    v_xz = u_centre + in_xz * u_extent;
    gl_Position = stage_position(vec3(v_xz.x, 0.0, v_xz.y));
}
#elif defined FRAGMENT_SHADER
uniform float u_dimmer;  // master dimmer 0..1
in vec2 v_xz;
uniform vec2 u_centre;
uniform float u_extent;
uniform vec3 u_grid;            // theme: grid line colour
uniform vec2 u_roots[8];        // the dancers' roots on the floor (MAX_DANCERS)
uniform int u_n_roots;          // how many dance
out vec4 f_color;

float grid_line(vec2 p, float spacing) {
    vec2 g = p / spacing;
    vec2 fw = max(fwidth(g), vec2(1e-4));
    vec2 d = abs(fract(g - 0.5) - 0.5) / fw;  // distance to the nearest line in pixels
    float line = 1.0 - min(min(d.x, d.y), 1.0);
    // Fade lines out where they get denser than a pixel (no moire far away).
    return line * clamp(1.5 - max(fw.x, fw.y) * 2.0, 0.0, 1.0);
}

void main() {
    float dist = length(v_xz - u_centre) / u_extent;
    float fade = 1.0 - smoothstep(0.35, 1.0, dist);
    float g = max(grid_line(v_xz, 0.5) * 0.55, grid_line(v_xz, 2.0));
    vec3 c = u_grid * g * fade;
    for (int k = 0; k < u_n_roots; k++) {
        c += vec3(0.02) * (1.0 - smoothstep(0.0, 1.0, length(v_xz - u_roots[k]) / 1.2)) * fade;
    }
    f_color = vec4(c * u_dimmer, 1.0);
}
#endif
