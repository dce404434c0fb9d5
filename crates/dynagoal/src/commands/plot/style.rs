//! What every figure shares: the embedded font, the method colours, the epoch colour ramp, and
//! number formats for axes.

use plotters::style::{FontStyle, RGBColor, register_font};
use std::sync::OnceLock;

/// The family every text element names. It is registered with DejaVu Sans, compiled in from
/// the `dejavu` crate (Bitstream Vera licence), so no text depends on the machine's fonts; SVG
/// viewers map the same name to their own sans-serif font.
pub const FONT: &str = "sans-serif";

/// Registers [`FONT`] with plotters once per process. Must run before anything is drawn.
pub fn register_fonts() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
            && register_font(FONT, FontStyle::Bold, dejavu::sans::bold()).is_ok()
    });
    anyhow::ensure!(ok, "the embedded DejaVu Sans font failed to load");
    Ok(())
}

/// Goal-method colours (matplotlib's "tab10"), assigned in sorted method order so a method keeps
/// its colour across the panels of one figure.
pub const METHOD_COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// Viridis at five evenly spaced stops; [`ramp`] interpolates between them.
const VIRIDIS: [(f64, f64, f64); 5] = [
    (68.0, 1.0, 84.0),
    (59.0, 82.0, 139.0),
    (33.0, 145.0, 140.0),
    (94.0, 201.0, 98.0),
    (253.0, 231.0, 37.0),
];

/// The colour of `t` in [0, 1] (clamped) on a dark-purple-to-yellow ramp (early to late).
pub fn ramp(t: f64) -> RGBColor {
    let scaled = t.clamp(0.0, 1.0) * (VIRIDIS.len() - 1) as f64;
    let low = (scaled.floor() as usize).min(VIRIDIS.len() - 2);
    let fraction = scaled - low as f64;
    let (a, b) = (VIRIDIS[low], VIRIDIS[low + 1]);
    let mix = |from: f64, to: f64| (from + (to - from) * fraction).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Env steps as an axis label: 0, 500, 25k, 1.5M.
pub fn format_steps_axis(steps: f64) -> String {
    let trimmed = |value: f64| {
        let text = format!("{value:.2}");
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    };
    match steps.abs() {
        magnitude if magnitude >= 1e6 => format!("{}M", trimmed(steps / 1e6)),
        magnitude if magnitude >= 1e3 => format!("{}k", trimmed(steps / 1e3)),
        _ => trimmed(steps),
    }
}

/// The legend box every plot draws: pale background, thin border, the embedded font.
pub fn draw_legend<
    'a,
    DB: plotters::prelude::DrawingBackend + 'a,
    CT: plotters::coord::CoordTranslate,
>(
    chart: &mut plotters::chart::ChartContext<'a, DB, CT>,
    position: plotters::chart::SeriesLabelPosition,
    font_size: u32,
) -> Result<(), plotters::drawing::DrawingAreaErrorKind<DB::ErrorType>> {
    use plotters::style::{BLACK, Color, WHITE};
    chart
        .configure_series_labels()
        .position(position)
        .label_font((FONT, font_size))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .draw()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_steps_are_short() {
        assert_eq!(format_steps_axis(0.0), "0");
        assert_eq!(format_steps_axis(500.0), "500");
        assert_eq!(format_steps_axis(25_000.0), "25k");
        assert_eq!(format_steps_axis(1_500_000.0), "1.5M");
        assert_eq!(format_steps_axis(12_250.0), "12.25k");
    }

    #[test]
    fn ramp_runs_from_purple_to_yellow() {
        assert_eq!(ramp(0.0), RGBColor(68, 1, 84));
        assert_eq!(ramp(1.0), RGBColor(253, 231, 37));
        assert_eq!(ramp(0.5), RGBColor(33, 145, 140));
        assert_eq!(ramp(2.0), ramp(1.0));
    }

    #[test]
    fn the_embedded_font_registers() {
        register_fonts().unwrap();
    }
}
