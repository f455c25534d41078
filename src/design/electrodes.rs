//! From a design to what a controller loads: one line per electrode (`electrodes.csv`) and,
//! for field hardware, the node potentials along each x-row chain (`potentials.csv`).
//!
//! **Electrodes.** Electrode $(c, r)$, column $c = p + 1$ and row $r = q + 1$ from 1 with
//! row 1 at $y = 0$, has its centre at $x = (c - \tfrac12)l_x/D_x$, $y = (r - \tfrac12)l_y/D_y$
//! (metres in a scene, membrane units otherwise), its value in the design's unit and the
//! limit that holds it ([`PatchStatus`]).
//!
//! **Potentials.** The electrodes of one x-row are a chain of $D_x + 1$ nodes at
//! $x_k = k\\,\ell$ ($\ell = l/D_x$ the pitch, $k = 0..D_x$); the field of patch $k$ (from 1)
//! is the drop across it, $E_k = (V_{k-1} - V_k)/\ell$, so
//! $$V_k = V_0 - S_k,\qquad S_k = \ell\sum_{p=1}^{k}E_p .$$
//! The ground offset $V_0$ of each row is free; the one that makes the largest $|V|$ least is
//! $V_0 = (\max_k S_k + \min_k S_k)/2$, and then $\max_k|V_k| = (\max S - \min S)/2$, half
//! the row's span. The report gives the largest $|V|$ over the rows (`voltage_peak_v`) and
//! the largest span (`voltage_span_v`): what the supply must deliver against ground, and
//! across one chain.

use serde::Serialize;
use std::fmt::Write;

use crate::model::patches::PatchGrid;
use crate::problem::constraints::PatchStatus;

/// One electrode of the array (a line of `electrodes.csv`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Electrode {
    /// From 1, row by row from row 1: $(r - 1)D_x + c$.
    pub id: usize,
    /// The x index, from 1.
    pub col: usize,
    /// The y index, from 1, row 1 at $y = 0$.
    pub row: usize,
    /// The centre, x (m in a scene, membrane units otherwise).
    pub x: f64,
    /// The centre, y.
    pub y: f64,
    /// What the electrode drives, in `unit`.
    pub value: f64,
    /// `1` (dimensionless amplitude), `V/m` (field) or `V` (zeta or gate volts).
    pub unit: &'static str,
    /// The limit that holds it.
    pub status: PatchStatus,
}

/// The electrodes of `grid` on a sheet of `extent` = (length, width), with `values` at
/// index $qD_x + p$ and their `status` (free where `status` is empty: nothing constrained).
pub fn electrodes(
    grid: &PatchGrid,
    extent: (f64, f64),
    values: &[f64],
    unit: &'static str,
    status: &[PatchStatus],
) -> Vec<Electrode> {
    each_electrode(grid, extent, values, unit, status).collect()
}

/// [`electrodes`] one at a time (no list in memory).
pub(crate) fn each_electrode<'a>(
    grid: &'a PatchGrid,
    extent: (f64, f64),
    values: &'a [f64],
    unit: &'static str,
    status: &'a [PatchStatus],
) -> impl Iterator<Item = Electrode> + 'a {
    let (dx, dy) = (extent.0 / grid.nx as f64, extent.1 / grid.ny as f64);
    (0..grid.ny)
        .flat_map(move |q| (0..grid.nx).map(move |p| (p, q)))
        .map(move |(p, q)| {
            let i = q * grid.nx + p;
            Electrode {
                id: i + 1,
                col: p + 1,
                row: q + 1,
                x: (p as f64 + 0.5) * dx,
                y: (q as f64 + 0.5) * dy,
                value: values[i],
                unit,
                status: status.get(i).copied().unwrap_or_default(),
            }
        })
}

/// Bytes one line of `electrodes.csv` takes at most: three counts of up to 10 digits,
/// three numbers of up to 24 characters, the unit, the status and the commas.
pub(crate) const ELECTRODE_LINE_MAX: usize = 3 * 10 + 3 * 24 + 3 + 9 + 8;

/// `electrodes.csv`: the header `id,col,row,x,y,value,unit,status` and one line per
/// electrode, row 1 (y = 0) first; numbers in their shortest form that reads back exactly.
pub fn electrodes_csv(list: &[Electrode]) -> String {
    electrodes_csv_of(list.iter().copied(), list.len())
}

/// [`electrodes_csv`] of `count` electrodes from an iterator, in one allocation.
pub(crate) fn electrodes_csv_of(list: impl Iterator<Item = Electrode>, count: usize) -> String {
    let mut out = String::with_capacity(ELECTRODE_LINE_MAX * count + 40);
    out.push_str("id,col,row,x,y,value,unit,status\n");
    let mut buf = ryu::Buffer::new();
    for e in list {
        let _ = write!(out, "{},{},{},", e.id, e.col, e.row);
        for v in [e.x, e.y, e.value] {
            out.push_str(number(&mut buf, v));
            out.push(',');
        }
        out.push_str(e.unit);
        out.push(',');
        out.push_str(e.status.name());
        out.push('\n');
    }
    out
}

/// `v` in its shortest form that reads back exactly (ryu), `NaN` where it is not finite.
pub(crate) fn number(buf: &mut ryu::Buffer, v: f64) -> &str {
    if v.is_finite() {
        buf.format_finite(v)
    } else {
        "NaN"
    }
}

/// The node potentials of every x-row chain of a field design (module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct Potentials {
    /// The patch grid.
    pub grid: PatchGrid,
    /// m: the chain's pitch $\ell$ (the node spacing along x).
    pub pitch: f64,
    /// V: node $k$ of row $q$ (from 0, y = 0 first) at index $q(D_x + 1) + k$.
    pub volts: Vec<f64>,
    /// V: the largest $|V|$ over every node.
    pub peak: f64,
    /// V: the largest $\max - \min$ within one row.
    pub span: f64,
}

impl Potentials {
    /// The chains of `field` (V/m at index $qD_x + p$) with node spacing `pitch` (m), each
    /// row's ground offset chosen to make its largest $|V|$ least.
    pub fn new(grid: &PatchGrid, pitch: f64, field: &[f64]) -> Potentials {
        let nodes = grid.nx + 1;
        let mut volts = vec![0.0; grid.ny * nodes];
        let (mut peak, mut span) = (0.0_f64, 0.0_f64);
        for (row, chain) in field.chunks(grid.nx).zip(volts.chunks_mut(nodes)) {
            // S_k, the running drop from node 0
            let mut s = 0.0;
            chain[0] = 0.0;
            for (k, e) in row.iter().enumerate() {
                s += e * pitch;
                chain[k + 1] = s;
            }
            let (min, max) = chain
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                    (a.min(v), b.max(v))
                });
            let v0 = 0.5 * (max + min);
            for v in chain.iter_mut() {
                *v = v0 - *v;
            }
            span = span.max(max - min);
            peak = peak.max(chain.iter().fold(0.0_f64, |a, v| a.max(v.abs())));
        }
        Potentials {
            grid: *grid,
            pitch,
            volts,
            peak,
            span,
        }
    }

    /// V/m: the field of each patch from the potentials, $(V_{k-1} - V_k)/\ell$.
    pub fn field(&self) -> Vec<f64> {
        let nodes = self.grid.nx + 1;
        self.volts
            .chunks(nodes)
            .flat_map(|c| c.windows(2).map(|w| (w[0] - w[1]) / self.pitch))
            .collect()
    }

    /// `potentials.csv`: the header `row,node,x,volts` and the $D_x + 1$ nodes of each row,
    /// row 1 (y = 0) first, node 0 at x = 0, x in metres.
    pub fn csv(&self) -> String {
        let nodes = self.grid.nx + 1;
        // two counts of up to 10 digits, two numbers of up to 24 characters, the commas
        let mut out = String::with_capacity(72 * self.volts.len() + 24);
        out.push_str("row,node,x,volts\n");
        let mut buf = ryu::Buffer::new();
        for (q, chain) in self.volts.chunks(nodes).enumerate() {
            for (k, v) in chain.iter().enumerate() {
                let _ = write!(out, "{},{k},", q + 1);
                out.push_str(number(&mut buf, k as f64 * self.pitch));
                out.push(',');
                out.push_str(number(&mut buf, *v));
                out.push('\n');
            }
        }
        out
    }
}

/// The row constant $c$ within $[c_-, c_+]$ that makes a chain's span least: with
/// $P_k = \sum_{i<k}x_i$ the chain of `row` ($k = 0..D$, up to its scale $\ell$ and its
/// ground offset), $c$ minimises $\max_k(P_k + ck) - \min_k(P_k + ck)$, twice the largest
/// $|V|$ once the offset centres the chain (a Chebyshev fit of the nodes by a line).
/// That span is convex and piecewise linear in $c$; golden-section search over the
/// interval finds its minimum to rounding (the interval shrinks by $0.618^{120}$).
pub(crate) fn least_span_shift(row: &[f64], c_lo: f64, c_hi: f64) -> f64 {
    let span = |c: f64| {
        let (mut p, mut lo, mut hi) = (0.0_f64, 0.0_f64, 0.0_f64);
        for (k, x) in row.iter().enumerate() {
            p += x;
            let v = p + c * (k + 1) as f64;
            lo = lo.min(v);
            hi = hi.max(v);
        }
        hi - lo
    };
    if c_lo.is_nan() || c_hi.is_nan() || c_lo > c_hi {
        return 0.0;
    }
    let g = 0.5 * (5.0_f64.sqrt() - 1.0);
    let (mut a, mut b) = (c_lo, c_hi);
    let (mut c1, mut c2) = (b - g * (b - a), a + g * (b - a));
    let (mut f1, mut f2) = (span(c1), span(c2));
    for _ in 0..120 {
        if f1 <= f2 {
            b = c2;
            (c2, f2) = (c1, f1);
            c1 = b - g * (b - a);
            f1 = span(c1);
        } else {
            a = c1;
            (c1, f1) = (c2, f2);
            c2 = a + g * (b - a);
            f2 = span(c2);
        }
    }
    let c = 0.5 * (a + b);
    // never worse than no shift (the least-norm chain), which lies in the interval
    if (c_lo..=c_hi).contains(&0.0) && span(0.0) <= span(c) {
        0.0
    } else {
        c
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_least_span_shift_is_the_best_of_a_fine_scan_and_no_worse_than_none() {
        let mut rng = crate::vector::Lcg(11);
        let mut next = || rng.next();
        let span = |row: &[f64], c: f64| {
            let (mut p, mut lo, mut hi) = (0.0_f64, 0.0_f64, 0.0_f64);
            for (k, x) in row.iter().enumerate() {
                p += x;
                lo = lo.min(p + c * (k + 1) as f64);
                hi = hi.max(p + c * (k + 1) as f64);
            }
            hi - lo
        };
        for n in [1usize, 2, 5, 17, 64] {
            for _ in 0..20 {
                // a drifting row (the case a shift helps) or a zero-sum one
                let drift = next();
                let row: Vec<f64> = (0..n).map(|_| 0.5 * next() + 0.4 * drift).collect();
                let lo = -1.0 - row.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = 1.0 - row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let c = super::least_span_shift(&row, lo, hi);
                assert!((lo..=hi).contains(&c), "{c} off [{lo}, {hi}]");
                let best = (0..=4000)
                    .map(|i| span(&row, lo + (hi - lo) * f64::from(i) / 4000.0))
                    .fold(f64::INFINITY, f64::min);
                let got = span(&row, c);
                assert!(
                    got <= best + 1e-12 * (1.0 + best),
                    "n = {n}: {got} against a scan's {best}"
                );
                assert!(got <= span(&row, 0.0) + 1e-15, "worse than no shift");
            }
        }
    }
    use super::*;

    #[test]
    fn the_chain_reproduces_its_field_and_centres_its_row() {
        let grid = PatchGrid::new(5, 3);
        let mut rng = crate::vector::Lcg(7);
        let field: Vec<f64> = (0..grid.len()).map(|_| 1e4 * rng.next()).collect();
        let pitch = 1e-3;
        let p = Potentials::new(&grid, pitch, &field);
        let back = p.field();
        let top = field.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        for (a, b) in back.iter().zip(&field) {
            assert!((a - b).abs() <= 1e-12 * top, "{a} against {b}");
        }
        for chain in p.volts.chunks(grid.nx + 1) {
            // the least peak: the largest and smallest node equally far from ground
            let max = chain.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let min = chain.iter().copied().fold(f64::INFINITY, f64::min);
            assert!((max + min).abs() <= 1e-12 * (max - min));
        }
        let spans = p
            .volts
            .chunks(grid.nx + 1)
            .map(|c| {
                c.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                    - c.iter().copied().fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max);
        assert!((p.span - spans).abs() <= 1e-12 * spans);
        // every row centred: the peak is half the widest row's span
        assert!((p.peak - 0.5 * p.span).abs() <= 1e-12 * p.span);
    }

    #[test]
    fn electrodes_run_from_row_one_at_y_zero() {
        let grid = PatchGrid::new(3, 2);
        let values: Vec<f64> = (0..6).map(f64::from).collect();
        let status = [PatchStatus::Lower; 6];
        let list = electrodes(&grid, (3.0, 2.0), &values, "V/m", &status);
        assert_eq!(list[0].row, 1);
        assert_eq!(list[0].col, 1);
        assert!((list[0].y - 0.5).abs() < 1e-15 && (list[4].x - 1.5).abs() < 1e-15);
        assert_eq!(list[4].id, 5);
        assert_eq!((list[4].col, list[4].row), (2, 2));
        let csv = electrodes_csv(&list);
        let mut lines = csv.lines();
        assert_eq!(lines.next(), Some("id,col,row,x,y,value,unit,status"));
        assert_eq!(lines.next(), Some("1,1,1,0.5,0.5,0.0,V/m,lower"));
        assert_eq!(csv.lines().count(), 7);
    }
}
