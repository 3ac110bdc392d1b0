//! Rounding a double to decimal places, for numbers written as text.

/// `x` rounded to `decimals` places (half away from zero), as the double
/// nearest to that decimal, so that serde_json's shortest representation
/// prints at most `decimals` places (`0.1 + 0.2` -> `0.3`). Non-finite
/// values and values too large to round (|x| 10^decimals >= 2^53, where
/// every double is already an integer multiple of the step) pass through.
pub fn round_decimals(x: f64, decimals: u32) -> f64 {
    const POW10: [f64; 16] = [
        1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
    ];
    let Some(&scale) = POW10.get(decimals as usize) else {
        return x;
    };
    let scaled = x * scale;
    if !scaled.is_finite() || scaled.abs() >= 9_007_199_254_740_992.0 {
        return x;
    }
    // n / 10^d: both exact, and IEEE division rounds correctly, so this is
    // the double nearest the decimal n * 10^-d.
    let rounded = scaled.round() / scale;
    if rounded == 0.0 {
        0.0
    } else {
        rounded
    }
}
