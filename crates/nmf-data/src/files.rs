//! The dataset's Parquet files (written with parquet's column API, no Arrow) and their
//! checksums.
//!
//! `trajectories-NNNNN.parquet`, one row per dense waypoint:
//!
//! | column | type | meaning |
//! |---|---|---|
//! | `trajectory` | INT64 | trajectory id: its slot in the dataset, or from `trajectories` on a near-goal trajectory (`trajectories + k · per_trajectory + j`, see [`crate::NearGoalConfig`]) |
//! | `waypoint` | INT32 | index along the trajectory, 0 = start |
//! | `goal` | INT32 | index of the goal pose (manifest `goals`) its label leads to (its trajectory's, unless the roadmap found a shorter way) |
//! | `r11 r21 r31 r12 r22 r32` | FLOAT | first two columns of the gripper rotation, object frame |
//! | `tx ty tz` | FLOAT | gripper position (flange), object frame, metres |
//! | `path_length` | FLOAT | the label: remaining path length to a grasp, metres — the roadmap's shortest (see `roadmap`), or `trajectory_length` without a roadmap |
//! | `trajectory_length` | FLOAT | remaining path length along its own trajectory (paper eq. 1), metres |
//!
//! `collisions-NNNNN.parquet`, one row per labelled pose: the nine pose columns, then
//! `collides` (BOOLEAN, exact gripper–object check) and `source` (INT32: 0 perturbed
//! waypoint, 1 perturbed grasp, 2 uniform around the object, 3 one of the trajectory's last
//! waypoints as it is).

use std::fs::File;
use std::io::Read;
use std::path::Path;
use std::sync::Arc;

use parquet::basic::Compression;
use parquet::column::reader::ColumnReader;
use parquet::data_type::{BoolType, FloatType, Int32Type, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::parser::parse_message_type;
use parquet::schema::types::ColumnPath;
use sha2::{Digest, Sha256};

use crate::{Error, Result};

/// The pose columns of both file kinds: the rotation's first two columns, then the
/// translation (the paper's 9-number pose).
pub const POSE_COLUMNS: [&str; 9] = ["r11", "r21", "r31", "r12", "r22", "r32", "tx", "ty", "tz"];

/// Trajectory rows of one file, column by column.
#[derive(Default)]
pub(crate) struct TrajectoryColumns {
    pub trajectory: Vec<i64>,
    pub waypoint: Vec<i32>,
    pub goal: Vec<i32>,
    pub pose: [Vec<f32>; 9],
    pub path_length: Vec<f32>,
    pub trajectory_length: Vec<f32>,
}

/// Collision-label rows of one file.
#[derive(Default)]
pub(crate) struct CollisionColumns {
    pub pose: [Vec<f32>; 9],
    pub collides: Vec<bool>,
    pub source: Vec<i32>,
}

fn pose_schema() -> String {
    POSE_COLUMNS
        .iter()
        .map(|c| format!("REQUIRED FLOAT {c};"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Snappy pages; no dictionary for the columns whose values rarely repeat (the poses and
/// the remaining path lengths): their dictionary would hold nearly every value once more,
/// beside the indices, at the cost of hashing each one.
fn props() -> Arc<WriterProperties> {
    let unique = POSE_COLUMNS.iter().chain(&["path_length"]);
    Arc::new(
        unique
            .fold(
                WriterProperties::builder().set_compression(Compression::SNAPPY),
                |b, c| b.set_column_dictionary_enabled(ColumnPath::from(*c), false),
            )
            .build(),
    )
}

fn pq(path: &Path) -> impl Fn(parquet::errors::ParquetError) -> Error + '_ {
    move |source| Error::Parquet {
        path: path.to_path_buf(),
        source,
    }
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.to_path_buf(),
        source,
    }
}

pub(crate) fn write_trajectories(path: &Path, c: &TrajectoryColumns) -> Result<()> {
    let schema = format!(
        "message trajectories {{ REQUIRED INT64 trajectory; REQUIRED INT32 waypoint; REQUIRED INT32 goal; {} REQUIRED FLOAT path_length; REQUIRED FLOAT trajectory_length; }}",
        pose_schema()
    );
    write_atomic(path, &schema, |rg| {
        let mut col = 0;
        while let Some(mut w) = rg.next_column()? {
            match col {
                0 => w
                    .typed::<Int64Type>()
                    .write_batch(&c.trajectory, None, None)?,
                1 => w
                    .typed::<Int32Type>()
                    .write_batch(&c.waypoint, None, None)?,
                2 => w.typed::<Int32Type>().write_batch(&c.goal, None, None)?,
                3..=11 => w
                    .typed::<FloatType>()
                    .write_batch(&c.pose[col - 3], None, None)?,
                12 => w
                    .typed::<FloatType>()
                    .write_batch(&c.path_length, None, None)?,
                _ => w
                    .typed::<FloatType>()
                    .write_batch(&c.trajectory_length, None, None)?,
            };
            w.close()?;
            col += 1;
        }
        Ok(())
    })
}

pub(crate) fn write_collisions(path: &Path, c: &CollisionColumns) -> Result<()> {
    let schema = format!(
        "message collisions {{ {} REQUIRED BOOLEAN collides; REQUIRED INT32 source; }}",
        pose_schema()
    );
    write_atomic(path, &schema, |rg| {
        let mut col = 0;
        while let Some(mut w) = rg.next_column()? {
            match col {
                0..=8 => w
                    .typed::<FloatType>()
                    .write_batch(&c.pose[col], None, None)?,
                9 => w.typed::<BoolType>().write_batch(&c.collides, None, None)?,
                _ => w.typed::<Int32Type>().write_batch(&c.source, None, None)?,
            };
            w.close()?;
            col += 1;
        }
        Ok(())
    })
}

type RowGroup<'a> = parquet::file::writer::SerializedRowGroupWriter<'a, File>;

/// One row group, written to a temporary name and renamed when complete.
fn write_atomic(
    path: &Path,
    schema: &str,
    fill: impl FnOnce(&mut RowGroup<'_>) -> parquet::errors::Result<()>,
) -> Result<()> {
    let schema = Arc::new(parse_message_type(schema).map_err(pq(path))?);
    let tmp = path.with_extension("parquet.tmp");
    let result = (|| {
        let file = File::create(&tmp).map_err(io(&tmp))?;
        let mut writer = SerializedFileWriter::new(file, schema, props()).map_err(pq(path))?;
        let mut rg = writer.next_row_group().map_err(pq(path))?;
        fill(&mut rg).map_err(pq(path))?;
        rg.close().map_err(pq(path))?;
        writer.close().map_err(pq(path))?;
        File::open(&tmp)
            .and_then(|f| f.sync_all())
            .map_err(io(&tmp))?;
        std::fs::rename(&tmp, path).map_err(io(path))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// All columns of a trajectory file.
pub(crate) fn read_trajectories(path: &Path) -> Result<TrajectoryColumns> {
    let mut pose: [Vec<f32>; 9] = Default::default();
    for (c, name) in pose.iter_mut().zip(POSE_COLUMNS) {
        *c = read_f32_column(path, name)?;
    }
    Ok(TrajectoryColumns {
        trajectory: read_i64_column(path, "trajectory")?,
        waypoint: read_i32_column(path, "waypoint")?,
        goal: read_i32_column(path, "goal")?,
        pose,
        path_length: read_f32_column(path, "path_length")?,
        trajectory_length: read_f32_column(path, "trajectory_length")?,
    })
}

/// Number of rows of a Parquet file.
pub fn row_count(path: &Path) -> Result<u64> {
    let file = File::open(path).map_err(io(path))?;
    let reader = SerializedFileReader::new(file).map_err(pq(path))?;
    Ok(reader.metadata().file_metadata().num_rows() as u64)
}

/// All values of a FLOAT column.
pub fn read_f32_column(path: &Path, name: &str) -> Result<Vec<f32>> {
    read_column(path, name, |r, rows, out: &mut Vec<f32>| match r {
        ColumnReader::FloatColumnReader(mut r) => read_all(&mut r, rows, out).map(|_| true),
        _ => Ok(false),
    })
}

/// All values of an INT32 column.
pub fn read_i32_column(path: &Path, name: &str) -> Result<Vec<i32>> {
    read_column(path, name, |r, rows, out: &mut Vec<i32>| match r {
        ColumnReader::Int32ColumnReader(mut r) => read_all(&mut r, rows, out).map(|_| true),
        _ => Ok(false),
    })
}

/// All values of an INT64 column.
pub fn read_i64_column(path: &Path, name: &str) -> Result<Vec<i64>> {
    read_column(path, name, |r, rows, out: &mut Vec<i64>| match r {
        ColumnReader::Int64ColumnReader(mut r) => read_all(&mut r, rows, out).map(|_| true),
        _ => Ok(false),
    })
}

/// All values of a BOOLEAN column.
pub fn read_bool_column(path: &Path, name: &str) -> Result<Vec<bool>> {
    read_column(path, name, |r, rows, out: &mut Vec<bool>| match r {
        ColumnReader::BoolColumnReader(mut r) => read_all(&mut r, rows, out).map(|_| true),
        _ => Ok(false),
    })
}

fn read_all<T: parquet::data_type::DataType>(
    r: &mut parquet::column::reader::ColumnReaderImpl<T>,
    rows: usize,
    out: &mut Vec<T::T>,
) -> parquet::errors::Result<()> {
    let mut read = 0;
    while read < rows {
        let (records, _, _) = r.read_records(rows - read, None, None, out)?;
        if records == 0 {
            break;
        }
        read += records;
    }
    Ok(())
}

/// Reads one column; `read` takes a row group's column reader and returns false when the
/// column has another type.
fn read_column<T, F>(path: &Path, name: &str, read: F) -> Result<Vec<T>>
where
    F: Fn(ColumnReader, usize, &mut Vec<T>) -> parquet::errors::Result<bool>,
{
    // The parquet crate panics on some malformed pages ("Decoder for dict should have
    // been set", found by the fuzz target) where it should return an error; every dataset
    // reader verifies the checksums first, and this guard makes a file that gets past
    // them an error too.
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        read_column_of(path, name, read)
    }))
    .unwrap_or_else(|_| {
        Err(Error::File(format!(
            "{}: column {name:?} cannot be decoded (a malformed Parquet page)",
            path.display()
        )))
    })
}

fn read_column_of<T, F>(path: &Path, name: &str, read: F) -> Result<Vec<T>>
where
    F: Fn(ColumnReader, usize, &mut Vec<T>) -> parquet::errors::Result<bool>,
{
    let file = File::open(path).map_err(io(path))?;
    let reader = SerializedFileReader::new(file).map_err(pq(path))?;
    let schema = reader.metadata().file_metadata().schema_descr_ptr();
    let index = (0..schema.num_columns())
        .find(|&i| schema.column(i).name() == name)
        .ok_or_else(|| Error::File(format!("{}: no column {name:?}", path.display())))?;
    let mut out = Vec::new();
    for g in 0..reader.num_row_groups() {
        let rg = reader.get_row_group(g).map_err(pq(path))?;
        let rows = rg.metadata().num_rows() as usize;
        let column = rg.get_column_reader(index).map_err(pq(path))?;
        if !read(column, rows, &mut out).map_err(pq(path))? {
            return Err(Error::File(format!(
                "{}: column {name:?} has another type",
                path.display()
            )));
        }
    }
    Ok(out)
}

/// SHA-256 of a file, hex.
pub(crate) fn sha256(path: &Path) -> Result<String> {
    let mut file = File::open(path).map_err(io(path))?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = file.read(&mut buf).map_err(io(path))?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    Ok(hex(&hasher.finalize()))
}

/// SHA-256 of bytes, hex (the form of every checksum in manifests and model files).
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The poses and remaining path lengths (nearly all distinct) go without a
    /// dictionary, the columns that repeat (ids, goals, a trajectory's length) with one,
    /// and every column reads back as written.
    #[test]
    fn only_the_repeating_columns_get_a_dictionary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("trajectories.parquet");
        let n = 5000;
        let c = TrajectoryColumns {
            trajectory: (0..n).map(|i| i / 50).collect(),
            waypoint: (0..n).map(|i| (i % 50) as i32).collect(),
            goal: (0..n).map(|i| (i / 50 % 4) as i32).collect(),
            pose: std::array::from_fn(|k| {
                (0..n).map(|i| (i as f32 * 0.37 + k as f32).sin()).collect()
            }),
            path_length: (0..n).map(|i| (50 - i % 50) as f32 * 0.013).collect(),
            trajectory_length: (0..n).map(|i| (i / 50) as f32 * 0.1).collect(),
        };
        write_trajectories(&path, &c).unwrap();
        let back = read_trajectories(&path).unwrap();
        assert_eq!(back.trajectory, c.trajectory);
        assert_eq!(back.waypoint, c.waypoint);
        assert_eq!(back.goal, c.goal);
        assert_eq!(back.pose, c.pose);
        assert_eq!(back.path_length, c.path_length);
        assert_eq!(back.trajectory_length, c.trajectory_length);
        let reader = SerializedFileReader::new(File::open(&path).unwrap()).unwrap();
        for column in reader.metadata().row_group(0).columns() {
            let name = column.column_descr().name();
            let unique = POSE_COLUMNS.contains(&name) || name == "path_length";
            assert_eq!(
                column.dictionary_page_offset().is_some(),
                !unique,
                "column {name}"
            );
        }
    }
}
