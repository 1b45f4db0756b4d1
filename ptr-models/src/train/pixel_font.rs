//! A 3 x 5 pixel font (capitals, digits, a few signs) for labels in PNG plots: tiny-skia draws no
//! text, and a plot whose panels are not named is of little use.

use tiny_skia::{Paint, Pixmap, Rect, Transform};

/// Glyphs as 15 characters, 5 rows of 3 (`#` lit), row-major.
const GLYPHS: [(char, &str); 44] = [
    ('a', ".#.#.#####.##.#"),
    ('b', "##.#.###.#.###."),
    ('c', ".###..#..#...##"),
    ('d', "##.#.##.##.###."),
    ('e', "####..##.#..###"),
    ('f', "####..##.#..#.."),
    ('g', ".###..#.##.#.##"),
    ('h', "#.##.#####.##.#"),
    ('i', "###.#..#..#.###"),
    ('j', "..#..#..##.#.#."),
    ('k', "#.##.###.#.##.#"),
    ('l', "#..#..#..#..###"),
    ('m', "#.########.##.#"),
    ('n', "##.#.##.##.##.#"),
    ('o', ".#.#.##.##.#.#."),
    ('p', "##.#.###.#..#.."),
    ('q', ".#.#.##.###..##"),
    ('r', "##.#.###.#.##.#"),
    ('s', ".###...#...###."),
    ('t', "###.#..#..#..#."),
    ('u', "#.##.##.##.####"),
    ('v', "#.##.##.##.#.#."),
    ('w', "#.##.########.#"),
    ('x', "#.##.#.#.#.##.#"),
    ('y', "#.##.#.#..#..#."),
    ('z', "###..#.#.#..###"),
    ('0', "####.##.##.####"),
    ('1', ".#.##..#..#.###"),
    ('2', "##...#.#.#..###"),
    ('3', "##...#.#...###."),
    ('4', "#.##.####..#..#"),
    ('5', "####..##...###."),
    ('6', ".###..####.####"),
    ('7', "###..#.#..#..#."),
    ('8', ".#.#.#.#.#.#.#."),
    ('9', "####.####..###."),
    ('_', "............###"),
    ('/', "..#..#.#.#..#.."),
    ('.', ".............#."),
    ('-', "......###......"),
    ('+', "....#.###.#...."),
    (':', "....#.....#...."),
    ('(', ".#.#..#..#...#."),
    (')', ".#...#..#..#.#."),
];

/// Width of one character cell (glyph and gap) at `scale`, in pixels.
pub fn advance(scale: f32) -> f32 {
    4.0 * scale
}

/// Draws `text` (case-insensitive; unknown characters as a box) with its top-left corner at
/// `(x, y)`, each font pixel a `scale` x `scale` square.
pub fn draw_text(pm: &mut Pixmap, text: &str, x: f32, y: f32, scale: f32, paint: &Paint<'_>) {
    for (i, ch) in text.chars().enumerate() {
        let ch = ch.to_ascii_lowercase();
        if ch == ' ' {
            continue;
        }
        let bits = GLYPHS
            .iter()
            .find(|g| g.0 == ch)
            .map(|g| g.1)
            .unwrap_or("####.##.##.####");
        let x0 = x + i as f32 * advance(scale);
        for (k, b) in bits.chars().enumerate() {
            if b != '#' {
                continue;
            }
            let (r, c) = ((k / 3) as f32, (k % 3) as f32);
            if let Some(rect) = Rect::from_xywh(x0 + c * scale, y + r * scale, scale, scale) {
                pm.fill_rect(rect, paint, Transform::identity(), None);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_glyph_is_five_rows_of_three() {
        for (c, g) in GLYPHS {
            assert_eq!(g.len(), 15, "glyph {c:?}");
            assert!(g.chars().all(|b| b == '#' || b == '.'), "glyph {c:?}");
        }
    }
}
