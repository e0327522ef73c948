// Included by the avatar's vertex shader (avatar.glsl): linear blend skinning,
// 4 bones per vertex. u_bones[b] takes bone b from the avatar's rest (aligned onto SMPL's)
// to the pose: [G_j | p_j - G_j s_j] of the SMPL joint j the bone follows
// (render/avatar.py). MAX_BONES there is this array's size.
uniform mat4 u_bones[128];

mat4 skin_matrix(vec4 joints, vec4 weights) {
    return weights.x * u_bones[int(joints.x)]
         + weights.y * u_bones[int(joints.y)]
         + weights.z * u_bones[int(joints.z)]
         + weights.w * u_bones[int(joints.w)];
}
