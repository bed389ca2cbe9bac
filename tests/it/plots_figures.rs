//! The figures are readable with every method: one style (colour and marker or dash) per method,
//! method names that do not overlap, every method in the overlay's legend, legends beside the
//! data, units on the axes, colour bars, square image pixels, sequence and track in the
//! heatmaps' names, and tick labels without a spurious ".0". SVGs are read as text.

use rotorcast::eval::plots::style::{method_style, style, tick, wrap};
use rotorcast::track::Method;
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

fn rotorcast() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rotorcast"))
}

/// One demo run (every method) shared by the tests: its folder.
fn demo() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let out = rotorcast()
            .args(["--quiet", "demo", "--sequences", "3", "--duration", "4", "--out"])
            .arg(tmp.path().join("d"))
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        tmp
    })
    .path()
    .join("d")
    .leak()
}

fn plots(prefix: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(demo().join("plots"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.extension().is_some_and(|x| x == "svg")
                && p.file_name().unwrap().to_string_lossy().starts_with(prefix)
        })
        .collect();
    v.sort();
    assert!(!v.is_empty(), "no {prefix}*.svg");
    v
}

/// A text element: x, y, font size, anchor, content.
struct Text {
    x: f64,
    y: f64,
    size: f64,
    anchor: String,
    text: String,
}

fn attr(tag: &str, name: &str) -> Option<String> {
    let i = tag.find(&format!(" {name}=\""))? + name.len() + 3;
    Some(tag[i..i + tag[i..].find('"')?].to_string())
}

fn texts(svg: &str) -> Vec<Text> {
    svg.split("<text")
        .skip(1)
        .map(|t| {
            let (tag, rest) = t.split_once('>').unwrap();
            let text = rest.split("</text>").next().unwrap().trim().to_string();
            let num = |n: &str| attr(tag, n).and_then(|v| v.parse().ok()).unwrap_or(0.0);
            Text {
                x: num("x"),
                y: num("y"),
                size: num("font-size"),
                anchor: attr(tag, "text-anchor").unwrap_or_default(),
                text,
            }
        })
        .collect()
}

fn svg_width(svg: &str) -> f64 {
    attr(svg.split_once('>').unwrap().0, "width").unwrap().parse().unwrap()
}

fn has_text(svg: &str, s: &str) -> bool {
    texts(svg).iter().any(|t| t.text == s)
}

#[test]
fn ten_methods_get_ten_colours_and_every_series_a_distinct_colour_and_marker() {
    let all: Vec<_> = Method::ALL.iter().map(|&m| method_style(m)).collect();
    assert_eq!(all.len(), 10);
    assert_eq!(
        all.iter().map(|s| s.colour).collect::<HashSet<_>>().len(),
        10,
        "one colour per method"
    );
    // Any number of series: colour and marker differ for the first 70, with the dash for 140.
    assert_eq!(
        (0..70).map(|i| (style(i).colour, style(i).shape)).collect::<HashSet<_>>().len(),
        70
    );
    assert_eq!(
        (0..140)
            .map(|i| (style(i).colour, style(i).shape, style(i).dash))
            .collect::<HashSet<_>>()
            .len(),
        140
    );
}

#[test]
fn tick_labels_of_integers_have_no_decimal_point() {
    assert_eq!(tick(&22000.0), "22000");
    assert_eq!(tick(&0.0), "0");
    assert_eq!(tick(&-0.0), "0");
    assert_eq!(tick(&2.5), "2.5");
    assert_eq!(tick(&(0.1 + 0.2)), "0.3");
    assert_eq!(tick(&-40.0), "-40");
}

#[test]
fn names_wrap_after_hyphens_within_the_width() {
    assert_eq!(wrap("kalman-rpm-rotor", 9), ["kalman-", "rpm-rotor"]);
    assert_eq!(wrap("kalman-rpm-rotor", 16), ["kalman-rpm-rotor"]);
    assert_eq!(wrap("imm", 4), ["imm"]);
    assert_eq!(
        wrap("no forecast: no per-rotor RPM estimates", 16),
        ["no forecast: no", "per-rotor RPM", "estimates"]
    );
}

#[test]
fn no_svg_has_an_integer_tick_label_ending_in_point_zero() {
    let all = plots("");
    assert!(all.len() >= 5, "{all:?}");
    for p in all {
        let svg = std::fs::read_to_string(&p).unwrap();
        for t in texts(&svg) {
            let bad = t.text.strip_suffix(".0").is_some_and(|h| {
                !h.is_empty() && h.trim_start_matches('-').chars().all(|c| c.is_ascii_digit())
            });
            assert!(!bad, "{}: tick {:?}", p.display(), t.text);
        }
    }
}

#[test]
fn boxplot_names_every_method_without_overlapping_labels() {
    let svg = std::fs::read_to_string(demo().join("plots/boxplot.svg")).unwrap();
    let ts = texts(&svg);
    // The label rows: centred texts that are pieces of method names (wrapped at hyphens).
    let names: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
    let pieces: Vec<&Text> = ts
        .iter()
        .filter(|t| {
            t.anchor == "middle"
                && !t.text.is_empty()
                && names.iter().any(|n| n.contains(t.text.as_str()))
        })
        .collect();
    for n in &names {
        let joined: String = pieces.iter().map(|t| t.text.as_str()).collect::<Vec<_>>().concat();
        assert!(joined.contains(n) || pieces.iter().any(|t| t.text == *n), "{n} not under its box");
    }
    // DejaVu Sans averages about 0.6 em per character (0.55 would be generous).
    let span = |t: &Text| {
        (
            t.x - t.text.chars().count() as f64 * t.size * 0.3,
            t.x + t.text.chars().count() as f64 * t.size * 0.3,
        )
    };
    for (i, a) in pieces.iter().enumerate() {
        for b in &pieces[i + 1..] {
            if (a.y - b.y).abs() < 1.0 {
                let (a0, a1) = span(a);
                let (b0, b1) = span(b);
                assert!(
                    a1 <= b0 || b1 <= a0,
                    "{:?} at {} and {:?} at {} overlap",
                    a.text,
                    a.x,
                    b.text,
                    b.x
                );
            }
        }
    }
    for unit in ["ADE (px)", "FDE (px)"] {
        assert!(has_text(&svg, unit), "boxplot: no axis {unit}");
    }
}

#[test]
fn horizon_and_rpm_legends_lie_beside_the_data_with_units_on_the_axes() {
    let svg = std::fs::read_to_string(demo().join("plots/error_vs_horizon.svg")).unwrap();
    let w = svg_width(&svg);
    let ts = texts(&svg);
    for m in Method::ALL {
        let t = ts
            .iter()
            .find(|t| t.text == m.name())
            .unwrap_or_else(|| panic!("{} not in the legend", m.name()));
        assert!(t.x > w - 220.0, "{}: legend at x = {} inside the data (width {w})", m.name(), t.x);
    }
    for unit in ["time ahead (s)", "mean displacement error (px)"] {
        assert!(has_text(&svg, unit), "horizon: no axis {unit}");
    }
    for p in plots("rpm_") {
        let svg = std::fs::read_to_string(&p).unwrap();
        let w = svg_width(&svg);
        let keys: Vec<Text> =
            texts(&svg).into_iter().filter(|t| t.text.starts_with("track ")).collect();
        assert!(!keys.is_empty(), "{}", p.display());
        assert!(keys.iter().all(|t| t.x > w - 200.0), "{}: legend inside the data", p.display());
        for unit in ["time (s)", "rotor speed (RPM)"] {
            assert!(has_text(&svg, unit), "{}: no axis {unit}", p.display());
        }
    }
}

#[test]
fn every_method_is_in_each_overlay_legend_beside_the_image_with_a_colour_bar() {
    for p in plots("overlay_") {
        let svg = std::fs::read_to_string(&p).unwrap();
        let w = svg_width(&svg);
        let ts = texts(&svg);
        for m in Method::ALL {
            let t = ts
                .iter()
                .find(|t| t.text == m.name())
                .unwrap_or_else(|| panic!("{}: {} not in the legend", p.display(), m.name()));
            assert!(t.x > w - 290.0, "{}: legend inside the image", p.display());
        }
        for unit in ["x (px)", "y (px)", "events per pixel in 33 ms"] {
            assert!(has_text(&svg, unit), "{}: no {unit}", p.display());
        }
    }
}

/// Rects of the given fills: (width, height).
fn rects(svg: &str, fills: &[&str]) -> Vec<(f64, f64)> {
    svg.split("<rect")
        .skip(1)
        .filter(|t| attr(t, "fill").is_some_and(|f| fills.contains(&f.as_str())))
        .map(|t| {
            (
                attr(t, "width").unwrap().parse().unwrap(),
                attr(t, "height").unwrap().parse().unwrap(),
            )
        })
        .collect()
}

fn check_heatmap(p: &Path, id: &str, rotor_centres: bool) {
    let name = p.file_name().unwrap().to_string_lossy().to_string();
    assert!(name.starts_with(&format!("heatmap_{id}_t")) && name.contains("_k"), "{name}");
    let svg = std::fs::read_to_string(p).unwrap();
    let ts = texts(&svg);
    let title = &ts
        .iter()
        .find(|t| t.text.starts_with("Sequence "))
        .unwrap_or_else(|| panic!("{name}: no title"))
        .text;
    assert!(title.starts_with(&format!("Sequence {id}, track ")), "{title}");
    for unit in [
        "x (px)",
        "y (px)",
        "F (events / px)",
        "ON→ON interval (ms)",
        "intervals per bin",
        "no event",
    ] {
        assert!(has_text(&svg, unit), "{name}: no {unit}");
    }
    assert!(
        ts.iter().any(|t| t.text.starts_with("propeller (F ≥ ")),
        "{name}: mask colours unexplained"
    );
    assert_eq!(
        ts.iter().any(|t| t.text.contains("rotor centre")),
        rotor_centres,
        "{name}: rotor centres named {}",
        !rotor_centres
    );
    // The mask's cells (its two colours) are square on the figure.
    let cells = rects(&svg, &["#1E1E1E", "#C8C8C8"]);
    assert!(cells.len() > 20, "{name}: {} cells", cells.len());
    for (w, h) in cells {
        assert!((w - h).abs() <= 1.0, "{name}: a {w} × {h} pixel");
    }
}

#[test]
fn heatmaps_name_sequence_and_track_with_square_pixels_units_and_a_colour_bar() {
    // The demo estimates per-rotor RPM: its rotor centres are drawn and named.
    for p in plots("heatmap_") {
        check_heatmap(&p, "0", true);
    }
    // `rpm --plots` without --per-rotor: no rotor centres, so none named; the sequence is the
    // folder of --sequence.
    let tmp = tempfile::tempdir().unwrap();
    let out = rotorcast()
        .args(["--quiet", "rpm", "--sequence"])
        .arg(demo().join("1"))
        .arg("--out")
        .arg(tmp.path().join("r.csv"))
        .arg("--plots")
        .arg(tmp.path().join("p"))
        .args(["--frames", "60"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let svgs: Vec<PathBuf> = std::fs::read_dir(tmp.path().join("p"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "svg"))
        .collect();
    assert!(!svgs.is_empty());
    for p in svgs {
        check_heatmap(&p, "1", false);
    }
}
