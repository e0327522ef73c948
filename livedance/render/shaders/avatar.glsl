// The dancer as a skinned character (render/avatar.py loads and aligns it): linear blend
// skinning in the vertex shader, lit like the capsules (key, hemisphere, rim light, beat
// accent) and tinted by the theme; the material's brightness shades the tint.
#if defined VERTEX_SHADER
in vec3 in_pos;      // rest position (SMPL's rest frame, metres)
in vec3 in_normal;
in vec4 in_joints;   // 4 bone indices
in vec4 in_weights;  // their weights (sum 1)
in float in_shade;   // material brightness 0..1

#include "stage.glsl"
#include "skin.glsl"
out vec3 v_world;
out vec3 v_normal;
out float v_shade;

void main() {
    mat4 m = skin_matrix(in_joints, in_weights);
    vec4 p = m * vec4(in_pos, 1.0);
    v_world = p.xyz;
    v_normal = mat3(m) * in_normal;
    v_shade = in_shade;
    gl_Position = stage_position(p.xyz);
}
#elif defined FRAGMENT_SHADER
uniform float u_dimmer;  // master dimmer 0..1
in vec3 v_world;
in vec3 v_normal;
in float v_shade;
uniform vec3 u_eye;
uniform vec3 u_body;     // theme: body colour
uniform vec3 u_rim;      // theme: rim light colour
uniform float u_accent;  // 0..1 beat pulse
uniform float u_edge_aa; // 1: fade the silhouette over a pixel (when there is no MSAA)
out vec4 f_color;

void main() {
    vec3 n = normalize(v_normal);
    vec3 view = normalize(u_eye - v_world);
    float ndv = dot(n, view);
    if (!gl_FrontFacing) { n = -n; ndv = -ndv; }
    vec3 key = normalize(vec3(0.4, 0.9, 0.6));
    float diffuse = max(dot(n, key), 0.0);
    float hemi = 0.5 + 0.5 * n.y;
    float rim = pow(1.0 - max(ndv, 0.0), 2.5);
    vec3 albedo = u_body * (0.55 + 0.45 * v_shade);
    vec3 c = albedo * (0.18 + 0.55 * diffuse + 0.25 * hemi)
           + u_rim * rim * (0.9 + 1.6 * u_accent)
           + albedo * 0.35 * u_accent;
    float edge = clamp(ndv / max(fwidth(ndv), 1e-4), 0.0, 1.0);
    f_color = vec4(c * u_dimmer, mix(1.0, edge, u_edge_aa));
}
#endif
