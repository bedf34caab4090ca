//! The node's RViz markers (`stork/markers`): a text marker with the best class, its confidence
//! and whether the grasp looks new, in `node.marker_frame`; and, for each patch whose taxel
//! positions the hand profile gives, its taxels as spheres coloured by pressure (over the
//! patch's configured range, else from the lowest to the highest pressure of the message), in
//! the patch's frame (named after the patch).

use crate::interface::markers::{ColorRgba, Marker, MarkerArray, Point, Pose, Quaternion, Vector3};
use crate::interface::msg::{ClassPosterior, Header, Time};

/// Namespace of the text marker.
pub const TEXT_NS: &str = "stork/decision";
/// Namespace of the taxel markers (one per patch, its id the patch's index).
pub const TAXELS_NS: &str = "stork/taxels";
/// Height of the text's capital letters, metres.
pub const TEXT_HEIGHT: f64 = 0.02;
/// Diameter of a taxel sphere, metres.
pub const TAXEL_DIAMETER: f64 = 0.004;

/// One patch as the markers draw it.
pub struct PatchView<'a> {
    /// The patch's name, which is its frame.
    pub name: &'a str,
    /// Its taxels' positions, metres, in its frame.
    pub positions: &'a [[f64; 3]],
    /// Its latest pressures (as many as positions; missing ones are drawn as 0).
    pub pressures: &'a [f64],
    /// The pressures drawn at the cold and the hot end of the colour scale.
    pub span: (f64, f64),
}

/// The text of the decision marker: `book 0.93`, or `new object 0.81 (best book 0.12)`.
pub fn decision_text(p: &ClassPosterior) -> String {
    if p.best_class.is_empty() {
        return format!("new object {:.2}", p.new_probability);
    }
    if p.new_probability >= p.confidence {
        return format!(
            "new object {:.2} (best {} {:.2})",
            p.new_probability, p.best_class, p.confidence
        );
    }
    format!("{} {:.2}", p.best_class, p.confidence)
}

/// A pressure as a colour: dark blue (`low` or less) through red to yellow (`high` or more).
pub fn heat(pressure: f64, (low, high): (f64, f64)) -> ColorRgba {
    let x = if high > low {
        ((pressure - low) / (high - low)).clamp(0.0, 1.0)
    } else {
        0.0
    } as f32;
    ColorRgba {
        r: (2.0 * x).min(1.0),
        g: (2.0 * x - 1.0).max(0.0),
        b: 0.5 * (1.0 - x),
        a: 1.0,
    }
}

fn marker(frame: &str, stamp: &Time, ns: &str, id: i32, kind: i32) -> Marker {
    Marker {
        header: Header {
            stamp: stamp.clone(),
            frame_id: frame.to_string(),
        },
        ns: ns.to_string(),
        id,
        r#type: kind,
        action: Marker::ADD,
        pose: Pose {
            position: Point::default(),
            orientation: Quaternion {
                w: 1.0,
                ..Default::default()
            },
        },
        ..Default::default()
    }
}

/// The markers after the posterior `p`: the text in `frame`, then one sphere list per patch.
pub fn markers(frame: &str, p: &ClassPosterior, patches: &[PatchView<'_>]) -> MarkerArray {
    let stamp = &p.header.stamp;
    let mut text = marker(frame, stamp, TEXT_NS, 0, Marker::TEXT_VIEW_FACING);
    text.text = decision_text(p);
    text.scale = Vector3 {
        z: TEXT_HEIGHT,
        ..Default::default()
    };
    text.color = if p.new_probability >= p.confidence {
        ColorRgba {
            r: 1.0,
            g: 0.6,
            b: 0.1,
            a: 1.0,
        }
    } else {
        ColorRgba {
            r: 1.0,
            g: 1.0,
            b: 1.0,
            a: 1.0,
        }
    };
    let mut out = vec![text];
    for (i, patch) in patches.iter().enumerate() {
        let mut m = marker(patch.name, stamp, TAXELS_NS, i as i32, Marker::SPHERE_LIST);
        m.scale = Vector3 {
            x: TAXEL_DIAMETER,
            y: TAXEL_DIAMETER,
            z: TAXEL_DIAMETER,
        };
        m.color = ColorRgba {
            r: 1.0,
            g: 1.0,
            b: 1.0,
            a: 1.0,
        };
        for (k, q) in patch.positions.iter().enumerate() {
            m.points.push(Point {
                x: q[0],
                y: q[1],
                z: q[2],
            });
            let pressure = patch.pressures.get(k).copied().unwrap_or(0.0);
            m.colors.push(heat(pressure, patch.span));
        }
        out.push(m);
    }
    MarkerArray { markers: out }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn posterior(best: &str, confidence: f64, new: f64) -> ClassPosterior {
        ClassPosterior {
            best_class: best.into(),
            confidence,
            new_probability: new,
            ..Default::default()
        }
    }

    #[test]
    fn the_text_names_the_class_or_a_new_object() {
        assert_eq!(decision_text(&posterior("", 0.0, 1.0)), "new object 1.00");
        assert_eq!(decision_text(&posterior("book", 0.93, 0.02)), "book 0.93");
        assert_eq!(
            decision_text(&posterior("book", 0.12, 0.81)),
            "new object 0.81 (best book 0.12)"
        );
    }

    #[test]
    fn taxels_are_spheres_at_their_positions_coloured_by_pressure() {
        let positions = [[0.0, 0.0, 0.01], [0.0, 0.005, 0.01]];
        let patches = [PatchView {
            name: "index",
            positions: &positions,
            pressures: &[0.0, 40.0],
            span: (0.0, 20.0),
        }];
        let a = markers("r_hand", &posterior("book", 0.9, 0.05), &patches);
        assert_eq!(a.markers.len(), 2);
        let (text, taxels) = (&a.markers[0], &a.markers[1]);
        assert_eq!(
            (text.header.frame_id.as_str(), text.r#type),
            ("r_hand", Marker::TEXT_VIEW_FACING)
        );
        assert_eq!(text.text, "book 0.90");
        assert_eq!(
            (taxels.header.frame_id.as_str(), taxels.r#type),
            ("index", Marker::SPHERE_LIST)
        );
        assert_eq!(taxels.points.len(), 2);
        assert_eq!(taxels.points[1].y, 0.005);
        assert_eq!(taxels.colors[0], heat(0.0, (0.0, 20.0)));
        assert_eq!(
            taxels.colors[1],
            ColorRgba {
                r: 1.0,
                g: 1.0,
                b: 0.0,
                a: 1.0
            },
            "clamped at full scale"
        );
        assert!(taxels.colors[0].b > 0.0 && taxels.colors[0].r == 0.0);
    }
}
