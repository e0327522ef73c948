// HUD text: one instanced quad per character, glyphs from a texture array (one layer per
// character of the bitmapped monospace font shipped with moderngl-window).
#if defined VERTEX_SHADER
in vec2 in_corner;     // 0..1 quad corner
in vec2 in_cell;       // instance: column, row of the character
in float in_glyph;     // instance: texture layer
uniform vec2 u_origin; // pixels, top-left of the text
uniform vec2 u_char;   // character size in pixels
uniform vec2 u_screen; // viewport size in pixels
out vec3 v_uvw;

void main() {
    vec2 px = u_origin + (in_cell + vec2(in_corner.x, in_corner.y)) * u_char;
    vec2 ndc = vec2(px.x / u_screen.x * 2.0 - 1.0, 1.0 - px.y / u_screen.y * 2.0);
    v_uvw = vec3(in_corner.x, in_corner.y, in_glyph);
    gl_Position = vec4(ndc, 0.0, 1.0);
}
#elif defined FRAGMENT_SHADER
in vec3 v_uvw;
uniform sampler2DArray u_font;
uniform vec3 u_color;
out vec4 f_color;

void main() {
    float a = texture(u_font, v_uvw).r;
    f_color = vec4(u_color * a, a);
}
#endif
