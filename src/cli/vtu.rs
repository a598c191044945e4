//! VTK XML UnstructuredGrid (`.vtu`, ASCII) writer for hex8 meshes and the `.pvd`
//! collection that strings frames into a time series.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use myofem::mesh::Mesh;

/// Why a frame or a collection cannot be written.
#[derive(Debug)]
pub enum VtuError {
    /// Nodal positions for a mesh with another number of nodes.
    PositionCount { got: usize, nodes: usize },
    /// A cell refers to a point the frame does not have.
    PointIndex { index: usize, points: usize },
    /// A `location` ("point" or "cell") field has `got` values instead of `ncomp × entries`.
    FieldLength {
        location: &'static str,
        name: String,
        got: usize,
        ncomp: usize,
        entries: usize,
    },
    /// A field or file name (`what`) that cannot stand in an XML attribute.
    NotAnAttribute { what: &'static str, name: String },
    /// A time in a collection is NaN or infinite.
    NonFiniteTime { time: f64, file: String },
    /// Writing the file failed.
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

impl std::fmt::Display for VtuError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            VtuError::PositionCount { got, nodes } => {
                write!(f, "{got} positions for a mesh of {nodes} nodes")
            }
            VtuError::PointIndex { index, points } => {
                write!(f, "cell refers to point {index} of {points}")
            }
            VtuError::FieldLength {
                location,
                name,
                got,
                ncomp,
                entries,
            } => write!(
                f,
                "{location} field '{name}' has {got} values, expected {ncomp} × {entries}"
            ),
            VtuError::NotAnAttribute { what, name } => {
                write!(f, "{what} name '{name}' is not a plain XML attribute")
            }
            VtuError::NonFiniteTime { time, file } => {
                write!(f, "time {time} of '{file}' is not finite")
            }
            VtuError::Io { path, source } => write!(f, "cannot write {}: {source}", path.display()),
        }
    }
}

impl std::error::Error for VtuError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            VtuError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

fn write_file(path: &Path, text: String) -> Result<(), VtuError> {
    std::fs::write(path, text).map_err(|source| VtuError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// A named nodal or cell field with `ncomp` components per entry, entries contiguous.
#[derive(Clone, Debug, PartialEq)]
pub struct Field {
    pub name: String,
    pub ncomp: usize,
    pub data: Vec<f64>,
}

impl Field {
    pub fn new(name: &str, ncomp: usize, data: Vec<f64>) -> Field {
        Field {
            name: name.to_string(),
            ncomp,
            data,
        }
    }
}

/// One frame: points, hex8 cells (VTK node order) and fields.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VtuFrame {
    pub points: Vec<[f64; 3]>,
    pub cells: Vec<[usize; 8]>,
    pub point_fields: Vec<Field>,
    pub cell_fields: Vec<Field>,
}

const VTK_HEXAHEDRON: u8 = 12;

/// Frame of `mesh` at nodal positions `x` (the reference `mesh.nodes` or a deformed state),
/// with the point field `displacement` (x − reference) and the cell fields `material`
/// (`Tissue::id`), `compartment` (−1 for passive tissue) and `fibre` (reference direction).
pub fn mesh_frame(mesh: &Mesh, x: &[[f64; 3]]) -> Result<VtuFrame, VtuError> {
    if x.len() != mesh.nodes.len() {
        return Err(VtuError::PositionCount {
            got: x.len(),
            nodes: mesh.nodes.len(),
        });
    }
    let hexes = &mesh.hexes;
    Ok(VtuFrame {
        points: x.to_vec(),
        cells: hexes.iter().map(|h| h.nodes).collect(),
        point_fields: vec![Field::new(
            "displacement",
            3,
            x.iter()
                .zip(&mesh.nodes)
                .flat_map(|(p, q)| [p[0] - q[0], p[1] - q[1], p[2] - q[2]])
                .collect(),
        )],
        cell_fields: vec![
            Field::new(
                "material",
                1,
                hexes.iter().map(|h| h.tissue.id() as f64).collect(),
            ),
            Field::new(
                "compartment",
                1,
                hexes
                    .iter()
                    .map(|h| h.compartment.map_or(-1.0, |c| c as f64))
                    .collect(),
            ),
            Field::new("fibre", 3, hexes.iter().flat_map(|h| h.fibre).collect()),
        ],
    })
}

fn check(frame: &VtuFrame) -> Result<(), VtuError> {
    let np = frame.points.len();
    for c in &frame.cells {
        if let Some(&a) = c.iter().find(|&&a| a >= np) {
            return Err(VtuError::PointIndex {
                index: a,
                points: np,
            });
        }
    }
    for (fields, n, what) in [
        (&frame.point_fields, np, "point"),
        (&frame.cell_fields, frame.cells.len(), "cell"),
    ] {
        for f in fields {
            if f.ncomp == 0 || f.data.len() != f.ncomp * n {
                return Err(VtuError::FieldLength {
                    location: what,
                    name: f.name.clone(),
                    got: f.data.len(),
                    ncomp: f.ncomp,
                    entries: n,
                });
            }
            if f.name.is_empty() || f.name.contains(['"', '<', '>', '&']) {
                return Err(VtuError::NotAnAttribute {
                    what: "field",
                    name: f.name.clone(),
                });
            }
        }
    }
    Ok(())
}

fn push_f64s(out: &mut String, v: impl Iterator<Item = f64>) {
    for (n, x) in v.enumerate() {
        out.push(if n % 9 == 0 { '\n' } else { ' ' });
        // `{:e}` prints the shortest representation that reads back to the same f64.
        let _ = write!(out, "{x:e}");
    }
    out.push('\n');
}

fn push_fields(out: &mut String, tag: &str, fields: &[Field]) {
    if fields.is_empty() {
        return;
    }
    let _ = writeln!(out, "      <{tag}>");
    for f in fields {
        // Scalars without NumberOfComponents (VTK's default 1), so readers give 1-D arrays.
        let ncomp = if f.ncomp == 1 {
            String::new()
        } else {
            format!(" NumberOfComponents=\"{}\"", f.ncomp)
        };
        let _ = write!(
            out,
            "        <DataArray type=\"Float64\" Name=\"{}\"{ncomp} format=\"ascii\">",
            f.name
        );
        push_f64s(out, f.data.iter().copied());
        let _ = writeln!(out, "        </DataArray>");
    }
    let _ = writeln!(out, "      </{tag}>");
}

/// The `.vtu` document of `frame` as a string.
pub fn vtu_string(frame: &VtuFrame) -> Result<String, VtuError> {
    check(frame)?;
    let mut o = String::new();
    o.push_str("<?xml version=\"1.0\"?>\n");
    o.push_str(
        "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n",
    );
    o.push_str("  <UnstructuredGrid>\n");
    let _ = writeln!(
        o,
        "    <Piece NumberOfPoints=\"{}\" NumberOfCells=\"{}\">",
        frame.points.len(),
        frame.cells.len()
    );
    push_fields(&mut o, "PointData", &frame.point_fields);
    push_fields(&mut o, "CellData", &frame.cell_fields);
    o.push_str("      <Points>\n");
    o.push_str("        <DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">");
    push_f64s(&mut o, frame.points.iter().flatten().copied());
    o.push_str("        </DataArray>\n      </Points>\n      <Cells>\n");
    o.push_str("        <DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">");
    for c in &frame.cells {
        o.push('\n');
        let s: Vec<String> = c.iter().map(|a| a.to_string()).collect();
        o.push_str(&s.join(" "));
    }
    o.push_str("\n        </DataArray>\n");
    o.push_str("        <DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">");
    for n in 0..frame.cells.len() {
        o.push(if n % 12 == 0 { '\n' } else { ' ' });
        let _ = write!(o, "{}", 8 * (n + 1));
    }
    o.push_str("\n        </DataArray>\n");
    o.push_str("        <DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">");
    for n in 0..frame.cells.len() {
        o.push(if n % 24 == 0 { '\n' } else { ' ' });
        let _ = write!(o, "{VTK_HEXAHEDRON}");
    }
    o.push_str(
        "\n        </DataArray>\n      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n",
    );
    Ok(o)
}

/// Writes `frame` to `path` as an ASCII VTK XML UnstructuredGrid.
pub fn write_vtu(path: impl AsRef<Path>, frame: &VtuFrame) -> Result<(), VtuError> {
    write_file(path.as_ref(), vtu_string(frame)?)
}

/// Writes a ParaView `.pvd` collection: one `(time, file)` per frame, `file` relative to
/// the directory of `path`.
pub fn write_pvd<S: AsRef<str>>(
    path: impl AsRef<Path>,
    frames: &[(f64, S)],
) -> Result<(), VtuError> {
    let path = path.as_ref();
    let mut o = String::new();
    o.push_str("<?xml version=\"1.0\"?>\n");
    o.push_str("<VTKFile type=\"Collection\" version=\"1.0\" byte_order=\"LittleEndian\">\n");
    o.push_str("  <Collection>\n");
    for (t, f) in frames {
        let f = f.as_ref();
        if !t.is_finite() {
            return Err(VtuError::NonFiniteTime {
                time: *t,
                file: f.to_string(),
            });
        }
        if f.contains(['"', '<', '>', '&']) {
            return Err(VtuError::NotAnAttribute {
                what: "file",
                name: f.to_string(),
            });
        }
        let _ = writeln!(
            o,
            "    <DataSet timestep=\"{t:e}\" group=\"\" part=\"0\" file=\"{f}\"/>"
        );
    }
    o.push_str("  </Collection>\n</VTKFile>\n");
    write_file(path, o)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_cube() -> VtuFrame {
        let points = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [1.0, 0.0, 1.0],
            [1.0, 1.0, 1.0],
            [0.0, 1.0, 1.0],
        ];
        VtuFrame {
            point_fields: vec![Field::new(
                "u",
                3,
                points
                    .iter()
                    .flat_map(|p| [0.1 * p[0], 0.0, -0.25])
                    .collect(),
            )],
            points,
            cells: vec![[0, 1, 2, 3, 4, 5, 6, 7]],
            cell_fields: vec![Field::new("material", 1, vec![2.0])],
        }
    }

    #[test]
    fn vtu_has_the_expected_structure_and_values() {
        let s = vtu_string(&unit_cube()).unwrap();
        assert!(s.starts_with("<?xml"));
        assert!(s.contains("<Piece NumberOfPoints=\"8\" NumberOfCells=\"1\">"));
        assert!(s.contains("Name=\"u\" NumberOfComponents=\"3\""));
        assert!(s.contains("Name=\"material\" format=\"ascii\">\n2e0\n"));
        assert!(s.contains("\n0 1 2 3 4 5 6 7\n"));
        for tag in [
            "VTKFile",
            "UnstructuredGrid",
            "Piece",
            "Points",
            "Cells",
            "PointData",
            "CellData",
        ] {
            assert_eq!(
                s.matches(&format!("<{tag}")).count(),
                s.matches(&format!("</{tag}>")).count(),
                "unbalanced <{tag}>"
            );
        }
        assert_eq!(
            s.matches("<DataArray").count(),
            s.matches("</DataArray>").count()
        );
        let types = s.split("Name=\"types\" format=\"ascii\">").nth(1).unwrap();
        assert_eq!(types.split("</DataArray>").next().unwrap().trim(), "12");
        // Round trip of the numbers: every value of the u field reads back exactly.
        let u = s
            .split("Name=\"u\" NumberOfComponents=\"3\" format=\"ascii\">")
            .nth(1)
            .unwrap();
        let vals: Vec<f64> = u
            .split("</DataArray>")
            .next()
            .unwrap()
            .split_whitespace()
            .map(|t| t.parse().unwrap())
            .collect();
        assert_eq!(vals, unit_cube().point_fields[0].data);
    }

    #[test]
    fn mesh_frame_carries_the_mesh_fields() {
        use myofem::mesh::Tissue;
        let mut m = Mesh::block([2, 1, 1], [2.0, 1.0, 1.0], Tissue::Tendon);
        m.hexes[1].tissue = Tissue::Muscle;
        m.hexes[1].compartment = Some(1);
        let x: Vec<[f64; 3]> = m.nodes.iter().map(|p| [p[0] * 1.5, p[1], p[2]]).collect();
        let f = mesh_frame(&m, &x).unwrap();
        assert_eq!(f.cells.len(), 2);
        assert_eq!(f.cell_fields[0].data, [3.0, 0.0]);
        assert_eq!(f.cell_fields[1].data, [-1.0, 1.0]);
        assert_eq!(f.point_fields[0].data[3 * 2], 1.0); // node 2 at x = 2 → 3
        assert!(matches!(
            mesh_frame(&m, &x[1..]),
            Err(VtuError::PositionCount { got: 11, nodes: 12 })
        ));
        assert!(vtu_string(&f).is_ok());
    }

    #[test]
    fn inconsistent_frames_are_refused() {
        let mut f = unit_cube();
        f.cell_fields[0].data.push(1.0);
        assert!(matches!(
            vtu_string(&f),
            Err(VtuError::FieldLength {
                location: "cell",
                got: 2,
                entries: 1,
                ..
            })
        ));
        let mut f = unit_cube();
        f.cells[0][7] = 8;
        assert!(matches!(
            vtu_string(&f),
            Err(VtuError::PointIndex {
                index: 8,
                points: 8
            })
        ));
        assert!(matches!(
            write_pvd("unused.pvd", &[(f64::NAN, "f.vtu")]),
            Err(VtuError::NonFiniteTime { .. })
        ));
    }

    #[test]
    fn pvd_lists_the_frames() {
        let dir = std::env::temp_dir().join(format!("myofem-pvd-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("s.pvd");
        write_pvd(&p, &[(0.0, "f0.vtu"), (0.5, "f1.vtu")]).unwrap();
        let s = std::fs::read_to_string(&p).unwrap();
        assert!(s.contains("type=\"Collection\""));
        assert!(s.contains("timestep=\"5e-1\" group=\"\" part=\"0\" file=\"f1.vtu\""));
        assert_eq!(s.matches("<DataSet").count(), 2);
        write_vtu(dir.join("f0.vtu"), &unit_cube()).unwrap();
        assert!(std::fs::metadata(dir.join("f0.vtu")).unwrap().len() > 100);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
