//! One colour per person, the same in every export (glTF material, overlay, top view), so a person
//! is recognised across them. Chosen to stay apart from each other and from the grey-blue floor.

const COLORS: [[u8; 3]; 10] = [
    [230, 97, 1],   // orange
    [31, 120, 180], // blue
    [51, 160, 44],  // green
    [227, 26, 28],  // red
    [106, 61, 154], // purple
    [177, 89, 40],  // brown
    [231, 41, 138], // pink
    [102, 166, 30], // olive
    [230, 171, 2],  // mustard
    [27, 158, 119], // teal
];

/// The colour of person `id` (sRGB, 8 bits).
pub fn person_color(id: usize) -> [u8; 3] {
    COLORS[id % COLORS.len()]
}

/// The same colour in linear light (glTF's `baseColorFactor`).
pub fn person_color_linear(id: usize) -> [f32; 3] {
    person_color(id).map(|c| srgb_to_linear(c as f32 / 255.0))
}

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
}
