// Included by the vertex shaders that place geometry on the stage (`#include
// "stage.glsl"`): the camera, the keystone warp, and the clip planes that keep everything
// outside the camera's frame out of the corner-pinned quad. Not a program of its own.
uniform mat4 u_view_proj;
uniform mat4 u_warp;  // keystone: a projective warp of clip space (identity when off)

vec4 stage_position(vec3 world) {
    vec4 clip = u_view_proj * vec4(world, 1.0);
    gl_ClipDistance[0] = clip.w + clip.x;
    gl_ClipDistance[1] = clip.w - clip.x;
    gl_ClipDistance[2] = clip.w + clip.y;
    gl_ClipDistance[3] = clip.w - clip.y;
    return u_warp * clip;
}
