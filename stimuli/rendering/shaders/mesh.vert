#version 330 core
// Vertex shader for stimuli.rendering.render: rigid model transforms only (no non-uniform scale), so the
// normal matrix is the rotation part of M * inst_m. Attribute locations come from pyrender's defines.
layout(location = 0) in vec3 position;
layout(location = NORMAL_LOC) in vec3 normal;
layout(location = TEXCOORD_0_LOC) in vec2 texcoord_0;  // the texture coordinates (zeros without textures)
layout(location = TEXCOORD_1_LOC) in vec2 texcoord_1;  // x: roughness, y: clear coat (0 or 1)
layout(location = COLOR_0_LOC) in vec4 color_0;  // linear base colour and alpha
layout(location = INST_M_LOC) in mat4 inst_m;

uniform mat4 M;
uniform mat4 V;
uniform mat4 P;

out vec3 frag_position;
out vec3 frag_normal;
out vec2 frag_uv;
out vec4 frag_base;
out float frag_roughness;
out float frag_coat;

void main()
{
    mat4 model = M * inst_m;
    vec4 world = model * vec4(position, 1.0);
    gl_Position = P * V * world;
    frag_position = world.xyz;
    frag_normal = mat3(model) * normal;
    frag_uv = texcoord_0;
    frag_base = color_0;
    frag_roughness = texcoord_1.x;
    frag_coat = texcoord_1.y;
}
