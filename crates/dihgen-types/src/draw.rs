//! Colours for depth images: the turbo colormap.

/// The turbo colormap (Mikhailov 2019) via its published degree-5 polynomial fit; `t` in [0, 1].
pub fn turbo(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0) as f64;
    let poly = |c: [f64; 6]| {
        let v = c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))));
        (v.clamp(0.0, 1.0) * 255.0).round() as u8
    };
    [
        poly([
            0.13572138,
            4.61539260,
            -42.66032258,
            132.13108234,
            -152.94239396,
            59.28637943,
        ]),
        poly([
            0.09140261,
            2.19418839,
            4.84296658,
            -14.18503333,
            4.27729857,
            2.82956604,
        ]),
        poly([
            0.10667330,
            12.64194608,
            -60.58204836,
            110.36276771,
            -89.90310912,
            27.34824973,
        ]),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turbo_endpoints_and_monotone_hue_path() {
        // Blue at the far end of the used range, green in the middle, red at the near end.
        let [r0, g0, b0] = turbo(0.1);
        assert!(b0 > 200 && b0 > r0 && b0 > g0, "{:?}", turbo(0.1));
        let [r5, g5, b5] = turbo(0.5);
        assert!(g5 > 200 && g5 > r5 && g5 > b5, "{:?}", turbo(0.5));
        let [r1, g1, b1] = turbo(0.93);
        assert!(r1 > 150 && r1 > 4 * g1 && r1 > 4 * b1, "{:?}", turbo(0.93));
        // Brightness never approaches the black background inside the used range.
        for i in 0..=100 {
            let t = 0.1 + (0.93 - 0.1) * i as f32 / 100.0;
            assert!(turbo(t).iter().map(|&c| c as u32).sum::<u32>() > 150, "{t}");
        }
        assert_eq!(turbo(-1.0), turbo(0.0));
        assert_eq!(turbo(2.0), turbo(1.0));
    }
}
