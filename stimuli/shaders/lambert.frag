#version 330 core
// Lean fragment shader for stimuli: Lambert diffuse from pyrender's directional
// lights plus ambient, gamma 2.2 as pyrender, one bilinear shadow-map tap instead of
// pyrender's 3x3 PCF. Uniform names are pyrender's, so pyrender sets them unchanged.
#define PI 3.141592653589793

struct DirectionalLight {
    vec3 color;
    float intensity;
    vec3 direction;
#ifdef DIRECTIONAL_LIGHT_SHADOWS
    sampler2D shadow_map;
    mat4 light_matrix;
#endif
};

struct Material {
    vec3 emissive_factor;
    vec4 base_color_factor;
};

uniform Material material;
uniform DirectionalLight directional_lights[MAX_DIRECTIONAL_LIGHTS];
uniform int n_directional_lights;
uniform vec3 ambient_light;

in vec3 frag_position;
in vec3 frag_normal;
in vec4 color_multiplier;

out vec4 frag_color;

#ifdef DIRECTIONAL_LIGHT_SHADOWS
float shadow_of(mat4 light_matrix, sampler2D shadow_map, float nl)
{
    vec4 proj = light_matrix * vec4(frag_position, 1.0);
    vec3 uvz = proj.xyz / proj.w * 0.5 + 0.5;
    if (uvz.z > 1.0) {
        return 0.0;
    }
    float bias = max(0.001 * (1.0 - nl), 0.0001) / proj.w;
    vec2 size = vec2(textureSize(shadow_map, 0));
    vec2 f = fract(uvz.xy * size + 0.5);
    vec2 c = floor(uvz.xy * size + 0.5) / size;
    vec2 t = 1.0 / size;
    float z = uvz.z - bias;
    float lb = z > texture(shadow_map, c).r ? 1.0 : 0.0;
    float lt = z > texture(shadow_map, c + vec2(0.0, t.y)).r ? 1.0 : 0.0;
    float rb = z > texture(shadow_map, c + vec2(t.x, 0.0)).r ? 1.0 : 0.0;
    float rt = z > texture(shadow_map, c + t).r ? 1.0 : 0.0;
    return mix(mix(lb, lt, f.y), mix(rb, rt, f.y), f.x);
}
#endif

void main()
{
    vec4 base = material.base_color_factor * color_multiplier;
    vec3 n = normalize(frag_normal);
    vec3 color = base.rgb * ambient_light;
    for (int i = 0; i < n_directional_lights; i++) {
        vec3 l = normalize(-directional_lights[i].direction);
        float nl = clamp(dot(n, l), 0.0, 1.0);
        vec3 light = directional_lights[i].intensity * directional_lights[i].color;
        vec3 diffuse = nl * light * base.rgb * (1.0 - 0.04) / PI;
#ifdef DIRECTIONAL_LIGHT_SHADOWS
        diffuse *= 1.0 - shadow_of(directional_lights[i].light_matrix,
                                   directional_lights[i].shadow_map, nl);
#endif
        color += diffuse;
    }
    color += material.emissive_factor;
    frag_color = clamp(vec4(pow(color, vec3(1.0 / 2.2)), base.a), 0.0, 1.0);
}
