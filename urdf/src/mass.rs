//! Link masses and inertias from parallelepipeds (the seed paper's Eq. 1-2).

/// Steel density, kg/m³ (the seed paper's "8·10⁻³" is kg/cm³).
pub const STEEL_DENSITY: f64 = 8000.0;

/// One solid box of a link, in the link's frame (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Box3 {
    /// Extent along x (w).
    pub w: f64,
    /// Extent along y (h).
    pub h: f64,
    /// Extent along z (d).
    pub d: f64,
    /// Centre of the box in the link frame.
    pub centre: [f64; 3],
}

/// The boxes of each link: base, then links 1-6. Centres are in each link's joint frame (z along the
/// link at the zero pose, x forward).
pub const LINK_BOXES: [(&str, &[Box3]); 7] = [
    (
        "base_link",
        &[
            Box3 {
                w: 0.30,
                h: 0.30,
                d: 0.03,
                centre: [0.0, 0.0, 0.015],
            },
            Box3 {
                w: 0.12,
                h: 0.12,
                d: 0.17,
                centre: [0.0, 0.0, 0.115],
            },
        ],
    ),
    (
        "link_1",
        &[
            Box3 {
                w: 0.26,
                h: 0.16,
                d: 0.07,
                centre: [0.05, 0.0, 0.035],
            },
            Box3 {
                w: 0.10,
                h: 0.08,
                d: 0.18,
                centre: [0.15, -0.06, 0.16],
            },
        ],
    ),
    (
        "link_2",
        &[Box3 {
            w: 0.08,
            h: 0.06,
            d: 0.59,
            centre: [0.0, -0.10, 0.295],
        }],
    ),
    (
        "link_3",
        &[Box3 {
            w: 0.20,
            h: 0.11,
            d: 0.09,
            centre: [-0.06, 0.0, 0.0],
        }],
    ),
    (
        "link_4",
        &[Box3 {
            w: 0.07,
            h: 0.07,
            d: 0.30,
            centre: [0.0, 0.0, 0.15],
        }],
    ),
    (
        "link_5",
        &[Box3 {
            w: 0.07,
            h: 0.06,
            d: 0.07,
            centre: [0.0, 0.0, 0.0],
        }],
    ),
    (
        "link_6",
        &[Box3 {
            w: 0.063,
            h: 0.063,
            d: 0.012,
            centre: [0.0, 0.0, 0.089],
        }],
    ),
];

/// Mass, centre of mass and inertia about it (link frame axes) of a set of boxes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertial {
    /// kg.
    pub mass: f64,
    /// Centre of mass in the link frame, m.
    pub com: [f64; 3],
    /// Ixx, Iyy, Izz, Ixy, Ixz, Iyz about the centre of mass, kg m².
    pub inertia: [f64; 6],
}

/// Eq. 1-2 for each box, combined with the parallel-axis theorem.
pub fn inertial_of(boxes: &[Box3], density: f64) -> Inertial {
    let masses: Vec<f64> = boxes.iter().map(|b| b.w * b.h * b.d * density).collect();
    let mass: f64 = masses.iter().sum();
    let mut com = [0.0; 3];
    for (b, m) in boxes.iter().zip(&masses) {
        for (c, x) in com.iter_mut().zip(b.centre) {
            *c += m * x / mass;
        }
    }
    let mut i = [0.0; 6];
    for (b, &m) in boxes.iter().zip(&masses) {
        let r = [
            b.centre[0] - com[0],
            b.centre[1] - com[1],
            b.centre[2] - com[2],
        ];
        // Eq. 2, the solid box about its own centre
        i[0] += m / 12.0 * (b.h * b.h + b.d * b.d) + m * (r[1] * r[1] + r[2] * r[2]);
        i[1] += m / 12.0 * (b.w * b.w + b.d * b.d) + m * (r[0] * r[0] + r[2] * r[2]);
        i[2] += m / 12.0 * (b.w * b.w + b.h * b.h) + m * (r[0] * r[0] + r[1] * r[1]);
        i[3] -= m * r[0] * r[1];
        i[4] -= m * r[0] * r[2];
        i[5] -= m * r[1] * r[2];
    }
    Inertial {
        mass,
        com,
        inertia: i,
    }
}

/// The estimate for every link, in [`LINK_BOXES`] order.
pub fn estimate() -> Vec<(&'static str, Inertial)> {
    LINK_BOXES
        .iter()
        .map(|(n, b)| (*n, inertial_of(b, STEEL_DENSITY)))
        .collect()
}

/// The per-link table as Markdown (what `MASS.md` holds).
pub fn table_markdown() -> String {
    let mut s = String::from(
        "| link | boxes | mass (kg) | Ixx | Iyy | Izz (kg m²) |\n|---|---|---|---|---|---|\n",
    );
    let mut total = 0.0;
    for ((name, inertial), (_, boxes)) in estimate().iter().zip(LINK_BOXES.iter()) {
        total += inertial.mass;
        s += &format!(
            "| {name} | {} | {:.2} | {:.4} | {:.4} | {:.4} |\n",
            boxes.len(),
            inertial.mass,
            inertial.inertia[0],
            inertial.inertia[1],
            inertial.inertia[2]
        );
    }
    s += &format!("| **total** | | **{total:.1}** (Comau: 160) | | | |\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_one_box_expect_eq_1_and_2() {
        let b = Box3 {
            w: 0.1,
            h: 0.2,
            d: 0.3,
            centre: [0.0; 3],
        };
        let i = inertial_of(&[b], 1000.0);
        let m = 0.1 * 0.2 * 0.3 * 1000.0; // m = w h d rho
        assert!((i.mass - m).abs() < 1e-12);
        assert!((i.inertia[0] - m / 12.0 * (0.04 + 0.09)).abs() < 1e-12);
        assert!((i.inertia[2] - m / 12.0 * (0.01 + 0.04)).abs() < 1e-12);
    }

    #[test]
    fn when_two_equal_boxes_apart_expect_parallel_axis_term() {
        let b = |x| Box3 {
            w: 0.1,
            h: 0.1,
            d: 0.1,
            centre: [x, 0.0, 0.0],
        };
        let one = inertial_of(&[b(0.0)], 1.0);
        let two = inertial_of(&[b(-0.5), b(0.5)], 1.0);
        assert!(two.com[0].abs() < 1e-12);
        assert!((two.inertia[1] - (2.0 * one.inertia[1] + 2.0 * one.mass * 0.25)).abs() < 1e-12);
    }

    #[test]
    fn mass_md_is_the_generated_table() {
        let committed = include_str!("../MASS.md");
        assert!(
            committed.contains(&table_markdown()),
            "MASS.md is stale: run `cargo run -p smart5-urdf --example generate`"
        );
    }
}
