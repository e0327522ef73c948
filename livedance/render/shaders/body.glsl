// The dancer: instanced tapered capsule segments (bones) and spheres (joints, head,
// hands, feet). One program for both: a sphere is a segment whose ends coincide.
#if defined VERTEX_SHADER
in vec3 in_pos;      // unit mesh: x,y on the ring (cos, sin), z = 0..1 along the bone
in vec3 in_normal;   // unit mesh normal in the same frame (z along the bone)
in vec3 in_a;        // instance: segment start (world, metres)
in vec3 in_b;        // instance: segment end
in vec2 in_r;        // instance: radius at a, radius at b

#include "stage.glsl"
out vec3 v_world;
out vec3 v_normal;

void main() {
    vec3 d = in_b - in_a;
    float len = length(d);
    vec3 w = len > 1e-6 ? d / len : vec3(0.0, 1.0, 0.0);
    vec3 helper = abs(w.y) < 0.9 ? vec3(0.0, 1.0, 0.0) : vec3(1.0, 0.0, 0.0);
    vec3 u = normalize(cross(helper, w));
    vec3 v = cross(w, u);
    // Hemispherical caps: the mesh's z runs -1..0 (cap at a), 0..1 (body), 1..2 (cap at b).
    float t = clamp(in_pos.z, 0.0, 1.0);
    float r = mix(in_r.x, in_r.y, t);
    vec3 centre = mix(in_a, in_b, t);
    vec3 n = normalize(u * in_normal.x + v * in_normal.y + w * in_normal.z);
    vec3 p = centre + n * r;
    v_world = p;
    v_normal = n;
    gl_Position = stage_position(p);
}
#elif defined FRAGMENT_SHADER
uniform float u_dimmer;  // master dimmer 0..1
in vec3 v_world;
in vec3 v_normal;
uniform vec3 u_eye;
uniform vec3 u_body;     // theme: body colour
uniform vec3 u_rim;      // theme: rim light colour
uniform float u_accent;  // 0..1 beat pulse
uniform float u_edge_aa; // 1: fade the silhouette over a pixel (when there is no MSAA)
out vec4 f_color;

void main() {
    vec3 n = normalize(v_normal);
    vec3 view = normalize(u_eye - v_world);
    vec3 key = normalize(vec3(0.4, 0.9, 0.6));
    float diffuse = max(dot(n, key), 0.0);
    float hemi = 0.5 + 0.5 * n.y;
    float rim = pow(1.0 - max(dot(n, view), 0.0), 2.5);
    vec3 c = u_body * (0.18 + 0.55 * diffuse + 0.25 * hemi)
           + u_rim * rim * (0.9 + 1.6 * u_accent)
           + u_body * 0.35 * u_accent;
    float ndv = dot(n, view);
    float edge = clamp(ndv / max(fwidth(ndv), 1e-4), 0.0, 1.0);
    f_color = vec4(c * u_dimmer, mix(1.0, edge, u_edge_aa));
}
#endif
