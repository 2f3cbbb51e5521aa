#version 330 core
// A plain skin shader for stimuli.render, cheaper on CPU rasterisers than pyrender's PBR one:
// wrapped Lambert diffuse (light bleeding past the terminator, as in skin) plus a broad
// Blinn-Phong highlight whose width follows the material's roughness, for pyrender's directional
// lights and ambient light; output gamma-encoded like pyrender's own shader. The look comes per
// vertex (frag_look: rgb base colour, a roughness), so the whole head is one draw call.
struct DirectionalLight {
    vec3 color;
    float intensity;
    vec3 direction;
};
uniform DirectionalLight directional_lights[MAX_DIRECTIONAL_LIGHTS];
uniform int n_directional_lights;
uniform vec3 cam_pos;
uniform vec3 ambient_light;

in vec3 frag_position;
in vec3 frag_normal;
in vec4 frag_look;
out vec4 frag_color;

const float WRAP = 0.35;

void main()
{
    vec3 n = normalize(frag_normal);
    vec3 v = normalize(cam_pos - frag_position);
    if (dot(n, v) < 0.0) n = -n;
    vec3 base = frag_look.rgb;
    float rough = clamp(frag_look.a, 0.05, 1.0);
    float shininess = 2.0 / (rough * rough * rough * rough) - 2.0;
    float spec_gain = 0.04 * (shininess + 8.0) / 25.0;
    vec3 color = ambient_light * base;
    for (int i = 0; i < n_directional_lights; i++) {
        vec3 l = normalize(-directional_lights[i].direction);
        vec3 radiance = directional_lights[i].intensity * directional_lights[i].color;
        float diffuse = max((dot(n, l) + WRAP) / (1.0 + WRAP), 0.0);
        vec3 h = normalize(l + v);
        float spec = spec_gain * pow(max(dot(n, h), 0.0), shininess) * step(0.0, dot(n, l));
        color += radiance * (base * diffuse / 3.14159265 + vec3(spec));
    }
    frag_color = clamp(vec4(pow(color, vec3(1.0 / 2.2)), 1.0), 0.0, 1.0);
}
