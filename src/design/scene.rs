//! Physical scenes: a device in SI units, its dimensionless scaling (paper §2.1, §4), and
//! the conversion between patch amplitudes and zeta potentials / electric fields.
//!
//! With $l^\* = l/\pi$ ($l$ the sheet's length along x), the scaling of §2.1 is
//! $$\epsilon = \frac{h_0}{l^\*},\quad B = \frac{E_Y h_m^3}{12(1-\nu^2)},\quad
//!   \lambda = \frac{B}{T l^{\*2}},\quad t^\* = \frac{12\mu l^{\*4}}{T h_0^3}.$$
//! The Helmholtz–Smoluchowski slip $u = -\varepsilon_p\zeta E/\mu$ with $f_F = u/2$ turns
//! eq. (2.14) into the dimensionless eq. (2.13) with the deformation, in metres,
//! $$\tilde d(x, y) = -K\sum_i \zeta_i E_i\\, d_i(x, y),\qquad K = \frac{6\varepsilon_p l^{\*3}}{T h_0^2},$$
//! $d_i$ the dimensionless unit-patch response. A sine deformation
//! $\tilde d_0 \sin(k_x\pi\tilde x/l)\sin(k_y\pi\tilde y/w)$ needs $\zeta = \zeta_0\cos(\cdot)\sin(\cdot)$ and
//! has (eqs. 4.3, 4.5) $\tilde d_0 = -K\zeta_0 E\\,k_x/F$ and $\tilde\tau_0 = t^\*/F$ with
//! $F = F(k_x, k_y l/w)$ the modal rate on the $\pi\times\pi w/l$ membrane.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use crate::error::{invalid, io_err, Result};
use crate::model::basis::{Membrane, ModalBasis};
use crate::model::patches::{Fill, PatchGrid};

/// The elastic sheet.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sheet {
    /// m, along x (image columns).
    pub length: f64,
    /// m, along y (image rows).
    pub width: f64,
    /// m, $h_m$.
    pub thickness: f64,
    /// Pa, $E_Y$.
    pub youngs_modulus: f64,
    /// Poisson's ratio $\nu$, in $(-1, 0.5]$.
    pub poisson_ratio: f64,
    /// N/m, isotropic pre-tension $T$.
    pub tension: f64,
}

/// The liquid film.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fluid {
    /// m, the liquid film's initial thickness $h_0$ (`film_thickness`; the older name
    /// `gap` is read too, with a deprecation warning).
    #[serde(alias = "gap")]
    pub film_thickness: f64,
    /// Pa s, $\mu$.
    pub viscosity: f64,
    /// F/m, $\varepsilon_p$.
    pub permittivity: f64,
}

/// What the electrodes can set per patch, with the limits that come with it.
///
/// In a scene file the kind is `actuation.hardware` (`"field"` or `"zeta"`) and its values
/// sit beside it in `[actuation]`; a value that belongs to the other kind is refused, not
/// ignored. In `report.json` it is an object tagged by `kind`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Hardware {
    /// A fixed zeta potential, a field per patch: $|E_i| \le E_{max}$.
    Field {
        /// V: the surface's zeta potential.
        zeta: f64,
        /// V/m: $E_{max}$, the bound on every patch's $|E_i|$.
        field_max: f64,
    },
    /// One shared field, a zeta potential per patch: $\zeta_{min}\le\zeta_i\le\zeta_{max}$.
    Zeta {
        /// V: the lowest zeta potential a patch can take.
        zeta_min: f64,
        /// V: the highest.
        zeta_max: f64,
        /// V/m: the bound on the shared field.
        field_max: f64,
        /// V/m: the shared field; absent, the design chooses it in (0, field_max].
        field: Option<f64>,
    },
}

impl Hardware {
    /// V/m: the field bound (per patch for field hardware, of the shared field for zeta).
    pub fn field_max(&self) -> f64 {
        match *self {
            Hardware::Field { field_max, .. } | Hardware::Zeta { field_max, .. } => field_max,
        }
    }

    /// The unit of the per-patch values: `V/m` (fields) or `V` (zeta potentials).
    pub fn unit(&self) -> &'static str {
        match self {
            Hardware::Field { .. } => "V/m",
            Hardware::Zeta { .. } => "V",
        }
    }

    /// The file the per-patch values go to: `field.csv` or `zeta.csv`.
    pub fn per_patch_file(&self) -> &'static str {
        match self {
            Hardware::Field { .. } => "field.csv",
            Hardware::Zeta { .. } => "zeta.csv",
        }
    }
}

/// The two kinds as they are named in a scene file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
enum HardwareKind {
    Field,
    Zeta,
}

/// $D$ or $[D_x, D_y]$.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ResolutionSpec {
    /// $D \times D$ patches.
    Square(usize),
    /// $D_x \times D_y$ patches.
    Grid([usize; 2]),
}

impl ResolutionSpec {
    /// The patch grid.
    pub fn grid(&self) -> PatchGrid {
        match *self {
            ResolutionSpec::Square(d) => PatchGrid::square(d),
            ResolutionSpec::Grid([nx, ny]) => PatchGrid::new(nx, ny),
        }
    }
}

/// The electrodes and their limits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ActuationFile", into = "ActuationFile")]
pub struct Actuation {
    /// The patch grid.
    pub resolution: ResolutionSpec,
    /// What the hardware drives per patch, and its limits.
    pub hardware: Hardware,
    /// `[row, col]` pairs in the amplitudes.csv layout (row 0 = top) held at zero.
    pub dead: Vec<[usize; 2]>,
    /// V/m (field hardware) or V (zeta hardware): $|v_i - v_j|$ over edge-adjacent patches.
    pub neighbour_max: Option<f64>,
    /// The neighbour limit binds diagonal pairs too.
    pub neighbour_diagonal: bool,
    /// $\sum_i|v_i|$ at most this (V/m or V).
    pub budget_l1: Option<f64>,
    /// $\sum_i v_i^2$ at most this ((V/m)² or V²).
    pub budget_l2: Option<f64>,
    /// `[row, col, value]`: patches stuck at a value (V/m or V).
    pub stuck: Vec<(usize, usize, f64)>,
    /// Groups of `[row, col]` patches wired together.
    pub tied: Vec<Vec<[usize; 2]>>,
    /// Zeta hardware: the gate calibration $\zeta(V_g)$ (`[actuation.gate]`), so that
    /// `electrodes.csv` holds gate voltages ([`crate::Calibration`]).
    pub gate: Option<crate::design::gate::GateSpec>,
    /// The electrodes' width over their pitch (`fill = F` or `[FX, FY]`), or the clear gap
    /// between neighbours in metres (`electrode_gap`); edge to edge when neither is given.
    pub electrodes: ElectrodeWidth,
    /// Field hardware: which of the designs of the same deformation `field.csv` and
    /// `potentials.csv` hold (`potentials = "least-norm"` or `"least-peak"`).
    pub potentials: ChainChoice,
    /// An array smaller than the sheet or offset in it (`pitch`, `origin`): the
    /// `resolution` electrodes at this pitch from this corner; the sheet edge to edge
    /// when absent.
    pub array: Option<ArrayPlacement>,
}

/// Where an electrode array sits on the floor: its pitch and its lower-left corner (m,
/// from the sheet's corner at x = y = 0). The sheet must span a whole number of pitches and
/// the corner sit on one: the design is then the sheet's full tiling at this pitch, with
/// the floor outside the array dead.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArrayPlacement {
    /// m: the electrode pitch along x and y.
    pub pitch: [f64; 2],
    /// m: the array's lower-left corner.
    pub origin: [f64; 2],
}

/// The tiling a scene designs on: the full grid, where the array sits in it, and its size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Layout {
    /// The sheet's tiling at the array's pitch (with the electrodes' fill).
    pub grid: PatchGrid,
    /// The array's first column and first row (row 0 at y = 0) in `grid`.
    pub offset: [usize; 2],
    /// The array's columns and rows.
    pub array: [usize; 2],
}

impl Layout {
    /// `[row, col]` of the array (row 0 its top row, as in amplitudes.csv) in `grid`'s
    /// layout (row 0 the sheet's top row).
    pub fn to_grid(&self, [row, col]: [usize; 2]) -> [usize; 2] {
        let q = self.offset[1] + (self.array[1] - 1 - row);
        [self.grid.ny - 1 - q, self.offset[0] + col]
    }

    /// Indices $qD_x + p$ of the patches of `grid` outside the array.
    pub fn outside(&self) -> Vec<usize> {
        let [ox, oy] = self.offset;
        let [ax, ay] = self.array;
        (0..self.grid.len())
            .filter(|i| {
                let (p, q) = (i % self.grid.nx, i / self.grid.nx);
                !(ox..ox + ax).contains(&p) || !(oy..oy + ay).contains(&q)
            })
            .collect()
    }
}

/// Among the field designs that deform the sheet identically (at full fill a field
/// constant along an x-row is the gauge), the one written.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ChainChoice {
    /// Every x-row's fields sum to zero (the least-norm design): each chain ends at the
    /// potential it starts from.
    #[default]
    LeastNorm,
    /// Each row's constant chosen, within the field bounds, to make the chain's largest
    /// |V| against ground least: a two-unknown Chebyshev fit per row. Rows a dead, stuck
    /// or cross-row tied patch holds, and every row under a neighbour limit or a budget
    /// (which the shift would change), stay least-norm.
    LeastPeak,
}

/// How wide the electrodes are within their pitch: see [`crate::Fill`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum ElectrodeWidth {
    /// Edge to edge, the paper's tiling.
    #[default]
    Full,
    /// Width over pitch per axis.
    Fill(Fill),
    /// The clear gap between neighbouring electrodes (m), along both axes.
    Gap(f64),
}

/// One number for both axes or `[X, Y]`, as `fill` and `pitch` are written.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
#[serde(untagged)]
enum PerAxis {
    Uniform(f64),
    Axes([f64; 2]),
}

/// `[actuation]` as it is written: the hardware's kind and the values of both kinds side by
/// side, sorted into [`Hardware`] by `TryFrom`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ActuationFile {
    resolution: ResolutionSpec,
    hardware: HardwareKind,
    #[serde(skip_serializing_if = "Option::is_none")]
    zeta: Option<f64>,
    field_max: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    zeta_min: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    zeta_max: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    field: Option<f64>,
    #[serde(default, deserialize_with = "exact::pairs")]
    dead: Vec<[usize; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    neighbour_max: Option<f64>,
    #[serde(default)]
    neighbour_diagonal: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    budget_l1: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    budget_l2: Option<f64>,
    #[serde(default, deserialize_with = "exact::triples")]
    stuck: Vec<(usize, usize, f64)>,
    #[serde(default, deserialize_with = "exact::groups")]
    tied: Vec<Vec<[usize; 2]>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    gate: Option<crate::design::gate::GateSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    fill: Option<PerAxis>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    electrode_gap: Option<f64>,
    #[serde(default, skip_serializing_if = "is_least_norm")]
    potentials: ChainChoice,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pitch: Option<PerAxis>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    origin: Option<[f64; 2]>,
}

#[allow(clippy::trivially_copy_pass_by_ref)] // serde's skip_serializing_if passes a reference
fn is_least_norm(c: &ChainChoice) -> bool {
    *c == ChainChoice::LeastNorm
}

/// `[row, col]` and `[row, col, value]` lists read with exactly their length: an entry of
/// another length (`dead = [[0, 1, 2, 3]]`) is an error, not cut to its first items.
mod exact {
    use serde::de::Error as _;
    use serde::{Deserialize, Deserializer};

    fn index<E: serde::de::Error>(v: f64) -> Result<usize, E> {
        if v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v < 9.007_199_254_740_992e15 {
            Ok(v as usize)
        } else {
            Err(E::custom(format!(
                "{v} is not a row or column index (a whole number from 0)"
            )))
        }
    }

    fn pair<E: serde::de::Error>(v: &[f64]) -> Result<[usize; 2], E> {
        match v {
            [r, c] => Ok([index(*r)?, index(*c)?]),
            _ => Err(E::custom(format!(
                "{v:?} is not a [row, col] pair ({} numbers)",
                v.len()
            ))),
        }
    }

    pub(super) fn pairs<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<[usize; 2]>, D::Error> {
        Vec::<Vec<f64>>::deserialize(d)?
            .iter()
            .map(|v| pair(v))
            .collect()
    }

    pub(super) fn groups<'de, D: Deserializer<'de>>(
        d: D,
    ) -> Result<Vec<Vec<[usize; 2]>>, D::Error> {
        Vec::<Vec<Vec<f64>>>::deserialize(d)?
            .iter()
            .map(|g| g.iter().map(|v| pair(v)).collect())
            .collect()
    }

    pub(super) fn triples<'de, D: Deserializer<'de>>(
        d: D,
    ) -> Result<Vec<(usize, usize, f64)>, D::Error> {
        Vec::<Vec<f64>>::deserialize(d)?
            .iter()
            .map(|v| match v[..] {
                [r, c, value] => Ok((index(r)?, index(c)?, value)),
                _ => Err(D::Error::custom(format!(
                    "{v:?} is not a [row, col, value] triple ({} numbers)",
                    v.len()
                ))),
            })
            .collect()
    }
}

impl TryFrom<ActuationFile> for Actuation {
    type Error = String;

    fn try_from(f: ActuationFile) -> std::result::Result<Actuation, String> {
        let foreign = |kind: &str, takes: &str, given: &[(&str, bool)]| {
            given.iter().find(|(_, g)| *g).map(|(name, _)| {
                format!("actuation.{name} does not apply to {kind} hardware, which takes {takes}")
            })
        };
        let hardware = match f.hardware {
            HardwareKind::Field => {
                if let Some(e) = foreign(
                    "field",
                    "zeta and field_max",
                    &[
                        ("zeta_min", f.zeta_min.is_some()),
                        ("zeta_max", f.zeta_max.is_some()),
                        ("field", f.field.is_some()),
                        ("gate", f.gate.is_some()),
                    ],
                ) {
                    return Err(e);
                }
                Hardware::Field {
                    zeta: f
                        .zeta
                        .ok_or("actuation.zeta is required for field hardware")?,
                    field_max: f.field_max,
                }
            }
            HardwareKind::Zeta => {
                if let Some(e) = foreign(
                    "zeta",
                    "zeta_min, zeta_max, field_max and optionally field",
                    &[("zeta", f.zeta.is_some())],
                ) {
                    return Err(e);
                }
                // a gate range gives the bounds instead ([`Scene::from_toml`] narrows these
                // open ends to the calibration's image of it)
                let gate_range = f.gate.as_ref().is_some_and(|g| g.gate_min.is_some());
                match (f.zeta_min, f.zeta_max) {
                    (Some(zeta_min), Some(zeta_max)) => Hardware::Zeta {
                        zeta_min,
                        zeta_max,
                        field_max: f.field_max,
                        field: f.field,
                    },
                    (None, None) if gate_range => Hardware::Zeta {
                        zeta_min: f64::NEG_INFINITY,
                        zeta_max: f64::INFINITY,
                        field_max: f.field_max,
                        field: f.field,
                    },
                    _ => return Err(
                        "actuation.zeta_min and actuation.zeta_max are required for zeta hardware (or the supply's range, actuation.gate's gate_min and gate_max)"
                            .into(),
                    ),
                }
            }
        };
        let electrodes = match (f.fill, f.electrode_gap) {
            (Some(_), Some(_)) => return Err(
                "give actuation.fill or actuation.electrode_gap, not both: they say the same thing"
                    .into(),
            ),
            (Some(PerAxis::Uniform(v)), None) => ElectrodeWidth::Fill(Fill::uniform(v)),
            (Some(PerAxis::Axes([x, y])), None) => ElectrodeWidth::Fill(Fill { x, y }),
            (None, Some(g)) => ElectrodeWidth::Gap(g),
            (None, None) => ElectrodeWidth::Full,
        };
        if f.potentials == ChainChoice::LeastPeak && f.hardware == HardwareKind::Zeta {
            return Err(
                "actuation.potentials chooses among field designs; zeta hardware has no chains"
                    .into(),
            );
        }
        let array =
            match (f.pitch, f.origin) {
                (None, Some(_)) => return Err(
                    "actuation.origin places an array of a given pitch: give actuation.pitch too"
                        .into(),
                ),
                (None, None) => None,
                (Some(p), origin) => Some(ArrayPlacement {
                    pitch: match p {
                        PerAxis::Uniform(v) => [v, v],
                        PerAxis::Axes(a) => a,
                    },
                    origin: origin.unwrap_or([0.0, 0.0]),
                }),
            };
        Ok(Actuation {
            array,
            potentials: f.potentials,
            electrodes,
            resolution: f.resolution,
            hardware,
            dead: f.dead,
            neighbour_max: f.neighbour_max,
            neighbour_diagonal: f.neighbour_diagonal,
            budget_l1: f.budget_l1,
            budget_l2: f.budget_l2,
            stuck: f.stuck,
            tied: f.tied,
            gate: f.gate,
        })
    }
}

impl From<Actuation> for ActuationFile {
    fn from(a: Actuation) -> ActuationFile {
        let (hardware, zeta, field_max, zeta_min, zeta_max, field) = match a.hardware {
            Hardware::Field { zeta, field_max } => {
                (HardwareKind::Field, Some(zeta), field_max, None, None, None)
            }
            Hardware::Zeta {
                zeta_min,
                zeta_max,
                field_max,
                field,
            } => (
                HardwareKind::Zeta,
                None,
                field_max,
                Some(zeta_min),
                Some(zeta_max),
                field,
            ),
        };
        let (fill, electrode_gap) = match a.electrodes {
            ElectrodeWidth::Full => (None, None),
            ElectrodeWidth::Fill(f) => (Some(PerAxis::Axes([f.x, f.y])), None),
            ElectrodeWidth::Gap(g) => (None, Some(g)),
        };
        ActuationFile {
            pitch: a.array.map(|p| PerAxis::Axes(p.pitch)),
            origin: a.array.map(|p| p.origin),
            potentials: a.potentials,
            fill,
            electrode_gap,
            resolution: a.resolution,
            hardware,
            zeta,
            field_max,
            zeta_min,
            zeta_max,
            field,
            dead: a.dead,
            neighbour_max: a.neighbour_max,
            neighbour_diagonal: a.neighbour_diagonal,
            budget_l1: a.budget_l1,
            budget_l2: a.budget_l2,
            stuck: a.stuck,
            tied: a.tied,
            gate: a.gate,
        }
    }
}

impl Actuation {
    /// The limits beyond the hardware's own bounds, in its units.
    pub fn constraints(&self) -> crate::problem::constraints::Constraints {
        crate::problem::constraints::Constraints {
            amplitude_min: None,
            amplitude_max: None,
            neighbour_max: self.neighbour_max,
            neighbour_diagonal: self.neighbour_diagonal,
            budget_l1: self.budget_l1,
            budget_l2: self.budget_l2,
            stuck: self.stuck.clone(),
            tied: self.tied.clone(),
        }
    }
}

/// What to make.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneTarget {
    /// Image path relative to the scene file, or `bump`.
    pub image: String,
    /// m: the deformation wanted where the image is black.
    pub height: f64,
    /// s since switch-on; steady state when absent.
    pub time: Option<f64>,
    /// Target = luminance instead of 1 - luminance.
    #[serde(default)]
    pub invert: bool,
    /// An array target whose row 0 is the top edge (arrays are read row 0 at y = 0).
    #[serde(default)]
    pub flip_y: bool,
    /// A weight image relative to the scene file (black = 1, white = 0 = don't care).
    pub weight: Option<String>,
    /// The weight of the weight image's zero (white) region instead of 0: a scalar weight
    /// outside a mask.
    pub weight_outside: Option<f64>,
}

/// A device: sheet, film, electrodes and target (`SCENE.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// The sheet (modulus, thickness, pre-tension).
    pub sheet: Sheet,
    /// The liquid film (viscosity, permittivity, thickness).
    pub fluid: Fluid,
    /// The patches and what drives them.
    pub actuation: Actuation,
    /// The shape wanted and its height.
    pub target: SceneTarget,
    /// Folder the scene was read from (relative image paths resolve against it).
    #[serde(skip)]
    pub base_dir: PathBuf,
    /// A line for each deprecated key the file used (a design adds them to its warnings).
    #[serde(skip)]
    pub deprecations: Vec<String>,
}

fn positive(name: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(format!(
            "{name} must be finite and positive (got {v})"
        )))
    }
}

fn finite(name: &str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(format!("{name} must be finite (got {v})")))
    }
}

impl Scene {
    /// Parses a scene from TOML text; `origin` names it in errors and anchors relative paths.
    pub fn from_toml(text: &str, origin: &Path) -> Result<Scene> {
        let mut scene: Scene = toml::from_str(text).map_err(|e| {
            // toml's own display quotes the line over several; one line names it instead
            let at = e.span().map_or(String::new(), |s| {
                let line = text[..s.start.min(text.len())].matches('\n').count() + 1;
                format!("line {line}: ")
            });
            crate::error::parse_error(origin, format!("{at}{}", e.message()))
        })?;
        scene.base_dir = origin.parent().map(Path::to_path_buf).unwrap_or_default();
        let table: toml::Table = toml::from_str(text).unwrap_or_default();
        if table
            .get("fluid")
            .and_then(toml::Value::as_table)
            .is_some_and(|f| f.contains_key("gap"))
        {
            scene.deprecations.push(
                "fluid.gap is deprecated: call the film's thickness fluid.film_thickness".into(),
            );
        }
        scene.bound_by_the_gate()?;
        Ok(scene)
    }

    /// Zeta hardware whose gate gives the supply's range: the zeta bounds become the
    /// calibration's image of `[gate_min, gate_max]`, within `zeta_min`/`zeta_max` where
    /// those are given too (an empty intersection is refused).
    fn bound_by_the_gate(&mut self) -> Result<()> {
        let Some(spec) = &self.actuation.gate else {
            return Ok(());
        };
        let Some((g_lo, g_hi)) = spec.range()? else {
            return Ok(());
        };
        let Some(cal) = self.gate_calibration()? else {
            return Ok(());
        };
        let (z_lo, z_hi) = cal.zeta_range(g_lo, g_hi)?;
        if let Hardware::Zeta {
            zeta_min, zeta_max, ..
        } = &mut self.actuation.hardware
        {
            let (lo, hi) = (zeta_min.max(z_lo), zeta_max.min(z_hi));
            if lo > hi {
                return Err(invalid(format!(
                    "the gate range [{g_lo}, {g_hi}] V sets zeta in [{z_lo}, {z_hi}] V, which misses actuation.zeta_min..zeta_max [{zeta_min}, {zeta_max}] V"
                )));
            }
            (*zeta_min, *zeta_max) = (lo, hi);
        }
        Ok(())
    }

    /// Reads and parses a scene file.
    pub fn from_path(path: &Path) -> Result<Scene> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| io_err(format!("cannot read {}", path.display()), e))?;
        Scene::from_toml(&text, path)
    }

    /// Checks every value is physical and the bounds are feasible.
    pub fn validate(&self) -> Result<()> {
        if self.target.weight_outside.is_some() && self.target.weight.is_none() {
            return Err(invalid(
                "target.weight_outside needs target.weight (the mask it is the weight outside of)",
            ));
        }
        if let Some(v) = self.target.weight_outside {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(format!(
                    "target.weight_outside must be finite and non-negative (got {v})"
                )));
            }
        }
        let s = &self.sheet;
        positive("sheet.length", s.length)?;
        positive("sheet.width", s.width)?;
        positive("sheet.thickness", s.thickness)?;
        positive("sheet.youngs_modulus", s.youngs_modulus)?;
        positive("sheet.tension", s.tension)?;
        if !(s.poisson_ratio.is_finite() && s.poisson_ratio > -1.0 && s.poisson_ratio <= 0.5) {
            return Err(invalid(format!(
                "sheet.poisson_ratio must lie in (-1, 0.5] (got {})",
                s.poisson_ratio
            )));
        }
        let f = &self.fluid;
        positive("fluid.film_thickness", f.film_thickness)?;
        positive("fluid.viscosity", f.viscosity)?;
        positive("fluid.permittivity", f.permittivity)?;
        let a = &self.actuation;
        let layout = self.layout()?;
        if layout.grid.len() != layout.array[0] * layout.array[1] && a.neighbour_max.is_some() {
            return Err(invalid(
                "actuation.neighbour_max with an array smaller than the sheet would bind the array's edge to the bare floor around it; it is not supported yet",
            ));
        }
        // dead, stuck and tied patches are the array's, in its own layout
        let grid = a.resolution.grid();
        positive("actuation.field_max", a.hardware.field_max())?;
        match a.hardware {
            Hardware::Field { zeta, .. } => {
                finite("actuation.zeta", zeta)?;
                if zeta == 0.0 {
                    return Err(invalid(
                        "actuation.zeta must be non-zero: a zero zeta potential drives no slip",
                    ));
                }
            }
            Hardware::Zeta {
                zeta_min: lo,
                zeta_max: hi,
                field_max,
                field,
            } => {
                finite("actuation.zeta_min", lo)?;
                finite("actuation.zeta_max", hi)?;
                if lo > hi {
                    return Err(invalid(format!(
                        "actuation.zeta_min ({lo}) exceeds actuation.zeta_max ({hi}): no zeta potential fits"
                    )));
                }
                if let Some(e) = field {
                    positive("actuation.field", e)?;
                    if e > field_max {
                        return Err(invalid(format!(
                            "actuation.field ({e}) exceeds actuation.field_max ({field_max})"
                        )));
                    }
                }
            }
        }
        for [row, col] in &a.dead {
            if *row >= grid.ny || *col >= grid.nx {
                return Err(invalid(format!(
                    "dead patch [{row}, {col}] is off the {} x {} grid (rows 0..{}, columns 0..{})",
                    grid.nx, grid.ny, grid.ny, grid.nx
                )));
            }
        }
        let dead: std::collections::BTreeSet<&[usize; 2]> = a.dead.iter().collect();
        if dead.len() == grid.len() {
            return Err(invalid(format!(
                "all {} patches are dead: nothing can move the sheet",
                grid.len()
            )));
        }
        a.constraints().validate(&grid)?;
        let t = &self.target;
        positive("target.height", t.height)?;
        if let Some(time) = t.time {
            positive("target.time", time)?;
        }
        // the scales of §2.1 must exist in double precision
        let sc = self.scaling();
        for (name, v, from) in [
            (
                "lambda = B/(T l*^2)",
                sc.lambda,
                "sheet.youngs_modulus, sheet.thickness, sheet.tension and sheet.length",
            ),
            (
                "t* = 12 mu l*^4/(T h0^3)",
                sc.t_star,
                "fluid.viscosity, fluid.film_thickness, sheet.tension and sheet.length",
            ),
            (
                "K = 6 eps l*^3/(T h0^2)",
                sc.deformation_factor,
                "fluid.permittivity, fluid.film_thickness, sheet.tension and sheet.length",
            ),
        ] {
            if !(v.is_finite() && v >= 0.0 && (v == 0.0 || (1e-250..=1e250).contains(&v))) {
                return Err(invalid(format!(
                    "the scale {name} = {v:e} is beyond double precision (accepted: 1e-250 to 1e250); it comes from {from}"
                )));
            }
        }
        if let Some(time) = t.time {
            let tau = time / sc.t_star;
            if !(tau.is_finite() && tau > 0.0) {
                return Err(invalid(format!(
                    "target.time / t* = {tau:e} is not a usable dimensionless time (t* = {:e} s)",
                    sc.t_star
                )));
            }
        }
        Ok(())
    }

    /// The gate calibration of zeta hardware (its table read against the scene's folder),
    /// if the scene gives one.
    pub fn gate_calibration(&self) -> Result<Option<crate::design::gate::Calibration>> {
        self.actuation
            .gate
            .as_ref()
            .map(|g| crate::design::gate::Calibration::from_spec(g, &self.base_dir))
            .transpose()
    }

    /// The weight image's path (resolved against the scene's folder), if any.
    pub fn weight_path(&self) -> Option<PathBuf> {
        self.target.weight.as_ref().map(|w| self.base_dir.join(w))
    }

    /// The image path (resolved against the scene's folder), or `None` for the bump.
    pub fn target_path(&self) -> Option<PathBuf> {
        if self.target.image == "bump" {
            None
        } else {
            Some(self.base_dir.join(&self.target.image))
        }
    }

    /// Reads the target (`bump`, an image or an array file, resolved against the scene's
    /// folder).
    pub fn open_target(&self) -> Result<crate::target::Target> {
        let options = crate::target::TargetOptions {
            invert: self.target.invert,
            flip_y: self.target.flip_y,
        };
        match self.target_path() {
            None => crate::target::Target::open("bump", options),
            Some(p) => crate::target::Target::open(&p.to_string_lossy(), options),
        }
    }

    /// The dimensionless scaling of this device.
    pub fn scaling(&self) -> Scaling {
        Scaling::new(&self.sheet, &self.fluid)
    }

    /// The patch grid with its electrodes' fill: `electrode_gap` over the pitch
    /// (sheet length over the columns, width over the rows).
    pub fn grid(&self) -> Result<PatchGrid> {
        Ok(self.layout()?.grid)
    }

    /// The tiling designed: the array's own grid, or with `pitch` the sheet's tiling at that
    /// pitch with the array placed in it (refused, in one line, where the sheet is not a
    /// whole number of pitches, the corner not on one, or the array off the sheet).
    pub fn layout(&self) -> Result<Layout> {
        let array = self.actuation.resolution.grid();
        array.validate()?;
        let (full, offset) = match self.actuation.array {
            None => (array, [0, 0]),
            Some(ArrayPlacement { pitch, origin }) => {
                let sides = [("x", self.sheet.length), ("y", self.sheet.width)];
                let counts = [array.nx, array.ny];
                let mut n = [0usize; 2];
                let mut o = [0usize; 2];
                for k in 0..2 {
                    let (axis, side) = sides[k];
                    positive(&format!("actuation.pitch along {axis}"), pitch[k])?;
                    finite(&format!("actuation.origin along {axis}"), origin[k])?;
                    let whole = |v: f64, what: &str| -> Result<usize> {
                        let r = v.round();
                        if (v - r).abs() <= 1e-9 * v.abs().max(1.0) && (0.0..1e9).contains(&r) {
                            Ok(r as usize)
                        } else {
                            Err(invalid(format!(
                                "{what} is {v:.6} pitches of {} m along {axis}, not a whole number: the array does not fall on a uniform tiling of the sheet, which the spectral design needs (choose a pitch that divides the sheet, or an origin on the pitch)",
                                pitch[k]
                            )))
                        }
                    };
                    n[k] = whole(side / pitch[k], &format!("the sheet's {side} m"))?;
                    o[k] = whole(origin[k] / pitch[k], &format!("the origin {} m", origin[k]))?;
                    if o[k] + counts[k] > n[k] {
                        return Err(invalid(format!(
                            "the array's {} electrodes from {} m at a pitch of {} m run past the sheet's {side} m along {axis}",
                            counts[k], origin[k], pitch[k]
                        )));
                    }
                }
                let full = PatchGrid::new(n[0], n[1]);
                full.validate()?;
                (full, o)
            }
        };
        let grid = full;
        let fill = match self.actuation.electrodes {
            ElectrodeWidth::Full => Fill::FULL,
            ElectrodeWidth::Fill(f) => f,
            ElectrodeWidth::Gap(g) => Fill::from_gap(
                g,
                (
                    self.sheet.length / grid.nx as f64,
                    self.sheet.width / grid.ny as f64,
                ),
            )?,
        };
        fill.validate()?;
        Ok(Layout {
            grid: grid.with_fill(fill),
            offset,
            array: [array.nx, array.ny],
        })
    }

    /// The constraints in the designed grid's layout (the array's stuck and tied patches
    /// placed in the sheet's tiling).
    pub fn constraints(&self) -> Result<crate::problem::constraints::Constraints> {
        let layout = self.layout()?;
        let mut c = self.actuation.constraints();
        for (row, col, _) in &mut c.stuck {
            [*row, *col] = layout.to_grid([*row, *col]);
        }
        for group in &mut c.tied {
            for rc in group.iter_mut() {
                *rc = layout.to_grid(*rc);
            }
        }
        Ok(c)
    }

    /// Dead patches as (p, q) grid indices (q = 0 the bottom row).
    /// With an array smaller than the sheet, the floor outside it too.
    pub fn dead_patches(&self) -> Result<Vec<(usize, usize)>> {
        let layout = self.layout()?;
        let nx = layout.grid.nx;
        let mut dead: Vec<(usize, usize)> = self
            .actuation
            .dead
            .iter()
            .map(|rc| {
                let [row, col] = layout.to_grid(*rc);
                (col, layout.grid.ny - 1 - row)
            })
            .collect();
        dead.extend(layout.outside().into_iter().map(|i| (i % nx, i / nx)));
        Ok(dead)
    }
}

/// The scaling of §2.1 and the factor from $\zeta E$ to metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Scaling {
    /// m, $l^\* = l/\pi$.
    pub l_star: f64,
    /// $\epsilon = h_0/l^\*$.
    pub epsilon: f64,
    /// N m, $B = E_Y h_m^3/12(1-\nu^2)$.
    pub bending_stiffness: f64,
    /// $\lambda = B/(T l^{\*2})$.
    pub lambda: f64,
    /// s, $t^\* = 12\mu l^{\*4}/(T h_0^3)$.
    pub t_star: f64,
    /// m per (V · V/m): $K = 6\varepsilon_p l^{\*3}/(T h_0^2)$, so $\tilde d = -K\sum\zeta_iE_i d_i$.
    pub deformation_factor: f64,
    /// The dimensionless membrane $\pi \times \pi w/l$.
    #[serde(skip)]
    pub membrane: Membrane,
    /// N/m: $E_Y h_m$, for the stretching ratio $\alpha$ (eq. 2.1).
    pub stretching_modulus: f64,
    /// N/m.
    pub tension: f64,
    /// m.
    pub gap: f64,
}

impl Scaling {
    /// Derives the scaling of a sheet on a film.
    pub fn new(sheet: &Sheet, fluid: &Fluid) -> Scaling {
        let l_star = sheet.length / PI;
        let b = sheet.youngs_modulus * sheet.thickness.powi(3)
            / (12.0 * (1.0 - sheet.poisson_ratio.powi(2)));
        Scaling {
            l_star,
            epsilon: fluid.film_thickness / l_star,
            bending_stiffness: b,
            lambda: b / (sheet.tension * l_star * l_star),
            t_star: 12.0 * fluid.viscosity * l_star.powi(4)
                / (sheet.tension * fluid.film_thickness.powi(3)),
            deformation_factor: 6.0 * fluid.permittivity * l_star.powi(3)
                / (sheet.tension * fluid.film_thickness.powi(2)),
            membrane: Membrane {
                length: PI,
                width: PI * sheet.width / sheet.length,
            },
            stretching_modulus: sheet.youngs_modulus * sheet.thickness,
            tension: sheet.tension,
            gap: fluid.film_thickness,
        }
    }

    fn sine_rate(&self, kx: f64, ky: f64) -> f64 {
        // on the pi x (pi w/l) membrane the modes are sin(kx x) sin(ky (l/w) y)
        let kyd = ky * self.membrane.length / self.membrane.width;
        let k2 = kx * kx + kyd * kyd;
        k2 * k2 * (self.lambda * k2 + 1.0)
    }

    /// The steady amplitude $\tilde d_0$ (m) of the sine deformation with wavenumbers
    /// $(k_x, k_y)$ driven by $\zeta_0\cos\sin$ under a field $E$ (eq. 4.3).
    pub fn sine_amplitude(&self, kx: f64, ky: f64, zeta0: f64, field: f64) -> f64 {
        -self.deformation_factor * zeta0 * field * kx / self.sine_rate(kx, ky)
    }

    /// The viscous–elastic timescale $\tilde\tau_0$ (s) of that deformation (eq. 4.5).
    pub fn sine_timescale(&self, kx: f64, ky: f64) -> f64 {
        self.t_star / self.sine_rate(kx, ky)
    }

    /// The dimensionless modal basis for a mode count and an optional time in seconds.
    pub fn basis(&self, modes: usize, time_s: Option<f64>) -> ModalBasis {
        ModalBasis {
            membrane: self.membrane,
            modes_x: modes,
            modes_y: modes,
            lambda: self.lambda,
            time: time_s.map(|t| t / self.t_star),
        }
    }
}
