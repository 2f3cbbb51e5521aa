#version 330 core
// A plain skin shader for stimuli.rendering.render, cheaper on CPU rasterisers than pyrender's PBR one:
// wrapped Lambert diffuse (light bleeding past the terminator, as in skin) plus a broad
// Blinn-Phong highlight whose width follows the material's roughness, for pyrender's directional
// lights and ambient light; output gamma-encoded like pyrender's own shader. The look comes per
// vertex (base colour and alpha, roughness), times the material's base-colour texture (sRGB) where
// it has one; a normal map perturbs the normal in a cotangent frame built from screen-space
// derivatives (no tangents needed). A transparent layer's light is weighted by its alpha; a clear
// coat (frag_coat 1: a cornea, a tear film) shows its highlight even where its alpha is 0.
// The scene's directional lights never move, so the renderer compiles them in as constants
// (stimuli.rendering.render.lights_glsl: N_LIGHTS, LIGHT_TOWARD, LIGHT_INTENSITY; white lights) in place
// of pyrender's uniform array: llvmpipe then unrolls the loop and folds the lights' arithmetic,
// which makes this shader about 1.4x faster there, with the same result.
struct Material {
    vec3 emissive_factor;
#ifdef USE_METALLIC_MATERIAL
    vec4 base_color_factor;
    float metallic_factor;
    float roughness_factor;
#endif
#ifdef HAS_NORMAL_TEX
    sampler2D normal_texture;
#endif
#ifdef HAS_BASE_COLOR_TEX
    sampler2D base_color_texture;
#endif
};
uniform Material material;
uniform vec3 cam_pos;
uniform vec3 ambient_light;

in vec3 frag_position;
in vec3 frag_normal;
in vec2 frag_uv;
in vec4 frag_base;
in float frag_roughness;
in float frag_coat;
out vec4 frag_color;

const float WRAP = 0.35;
SCENE_LIGHTS

void main()
{
    vec3 n = normalize(frag_normal);
    vec3 v = normalize(cam_pos - frag_position);
    if (dot(n, v) < 0.0) n = -n;
    vec4 base = frag_base;
#ifdef HAS_BASE_COLOR_TEX
    vec4 tex = texture(material.base_color_texture, frag_uv);
    base *= vec4(pow(tex.rgb, vec3(2.2)), tex.a);
#endif
#ifdef HAS_NORMAL_TEX
    vec3 dp1 = dFdx(frag_position), dp2 = dFdy(frag_position);
    vec2 duv1 = dFdx(frag_uv), duv2 = dFdy(frag_uv);
    vec3 dp2perp = cross(dp2, n), dp1perp = cross(n, dp1);
    vec3 t = dp2perp * duv1.x + dp1perp * duv2.x;
    vec3 b = dp2perp * duv1.y + dp1perp * duv2.y;
    float invmax = inversesqrt(max(dot(t, t), dot(b, b)) + 1e-20);
    vec3 m = texture(material.normal_texture, frag_uv).xyz * 2.0 - 1.0;
    n = normalize(mat3(t * invmax, b * invmax, n) * m);
#endif
    float rough = clamp(frag_roughness, 0.05, 1.0);
    float shininess = 2.0 / (rough * rough * rough * rough) - 2.0;
    float spec_gain = 0.04 * (shininess + 8.0) / 25.0;
    vec3 color = ambient_light * base.rgb * base.a;
    float highlight = 0.0;
    float spec_weight = max(base.a, frag_coat);
    for (int i = 0; i < N_LIGHTS; i++) {
        vec3 l = LIGHT_TOWARD[i];
        vec3 radiance = vec3(LIGHT_INTENSITY[i]);
        float diffuse = max((dot(n, l) + WRAP) / (1.0 + WRAP), 0.0);
        vec3 h = normalize(l + v);
        float spec = spec_gain * pow(max(dot(n, h), 0.0), shininess) * step(0.0, dot(n, l));
        color += radiance * (base.rgb * diffuse / 3.14159265) * base.a + radiance * spec * spec_weight;
        highlight += spec * LIGHT_INTENSITY[i];
    }
    float alpha = clamp(base.a + frag_coat * highlight, 0.0, 1.0);
    vec3 shaded = base.a >= 1.0 ? color : color / max(alpha, 1e-4);  // blended with alpha by pyrender
    frag_color = clamp(vec4(pow(shaded, vec3(1.0 / 2.2)), alpha), 0.0, 1.0);
}
