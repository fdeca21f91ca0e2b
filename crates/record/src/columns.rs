//! Column buffers: per-tick values are appended to plain vectors and sent with
//! `send_columns` in one chunk per entity and flush, instead of one `log` call
//! (and one Arrow serialization) per entity and tick.

use rerun::SerializedComponentColumn;
use rerun::{EntityPath, RecordingStream, RecordingStreamResult, TimeColumn};

use crate::paths::{TIMELINE_SIM_TIME, TIMELINE_TICK};

/// The two timelines of the rows buffered for one entity.
#[derive(Debug, Default)]
pub(crate) struct TimeIndex {
    ticks: Vec<i64>,
    sim_time_s: Vec<f64>,
}

impl TimeIndex {
    fn push(&mut self, tick: i64, sim_time_s: f64) {
        self.ticks.push(tick);
        self.sim_time_s.push(sim_time_s);
    }

    fn len(&self) -> usize {
        self.ticks.len()
    }

    fn take_columns(&mut self) -> [TimeColumn; 2] {
        [
            TimeColumn::new_sequence(TIMELINE_TICK, std::mem::take(&mut self.ticks)),
            TimeColumn::new_duration_secs(TIMELINE_SIM_TIME, std::mem::take(&mut self.sim_time_s)),
        ]
    }
}

/// A fixed-width batch of scalars per row (`Scalars`), e.g. the three components of e_v.
#[derive(Debug)]
pub(crate) struct ScalarColumn {
    path: EntityPath,
    width: usize,
    index: TimeIndex,
    values: Vec<f64>,
}

impl ScalarColumn {
    pub(crate) fn new(path: impl Into<EntityPath>, width: usize) -> Self {
        Self {
            path: path.into(),
            width,
            index: TimeIndex::default(),
            values: Vec::new(),
        }
    }

    /// Appends one row.
    ///
    /// # Panics
    /// If `row.len()` differs from the width given at construction (a recorder bug).
    pub(crate) fn push(&mut self, tick: i64, sim_time_s: f64, row: &[f64]) {
        assert_eq!(row.len(), self.width, "row width of {}", self.path);
        self.index.push(tick, sim_time_s);
        self.values.extend_from_slice(row);
    }

    pub(crate) fn flush(&mut self, stream: &RecordingStream) -> RecordingStreamResult<()> {
        if self.index.len() == 0 {
            return Ok(());
        }
        let rows = self.index.len();
        let columns: Vec<SerializedComponentColumn> =
            rerun::Scalars::new(std::mem::take(&mut self.values))
                .columns(std::iter::repeat_n(self.width, rows))?
                .collect();
        stream.send_columns(self.path.clone(), self.index.take_columns(), columns)
    }
}

/// A rigid transform per row (`Transform3D`: translation and quaternion, and
/// the named frames it relates when it has them).
#[derive(Debug)]
pub(crate) struct TransformColumn {
    path: EntityPath,
    /// `(parent_frame, child_frame)`; without them the transform relates the
    /// entity's implicit frame to its parent entity's.
    frames: Option<(String, String)>,
    index: TimeIndex,
    translations: Vec<[f32; 3]>,
    /// xyzw, Rerun's order.
    quaternions: Vec<[f32; 4]>,
}

impl TransformColumn {
    /// The pose of the entity in its parent entity.
    pub(crate) fn new(path: impl Into<EntityPath>) -> Self {
        Self {
            path: path.into(),
            frames: None,
            index: TimeIndex::default(),
            translations: Vec::new(),
            quaternions: Vec::new(),
        }
    }

    /// The pose of the named frame `child` in the named frame `parent`, logged
    /// at `path`. Rerun reads a transform's frames row by row, so every row
    /// carries them.
    pub(crate) fn between_frames(
        path: impl Into<EntityPath>,
        parent: impl Into<String>,
        child: impl Into<String>,
    ) -> Self {
        Self {
            frames: Some((parent.into(), child.into())),
            ..Self::new(path)
        }
    }

    pub(crate) fn push(&mut self, tick: i64, sim_time_s: f64, pose: &nalgebra::Isometry3<f64>) {
        self.index.push(tick, sim_time_s);
        let (translation, quaternion) = crate::convert::pose_parts(pose);
        self.translations.push(translation);
        self.quaternions.push(quaternion);
    }

    pub(crate) fn flush(&mut self, stream: &RecordingStream) -> RecordingStreamResult<()> {
        if self.index.len() == 0 {
            return Ok(());
        }
        let quaternions = std::mem::take(&mut self.quaternions)
            .into_iter()
            .map(rerun::Quaternion::from_xyzw);
        let rows = self.translations.len();
        let mut transform = rerun::Transform3D::new()
            .with_many_translation(std::mem::take(&mut self.translations))
            .with_many_quaternion(quaternions);
        if let Some((parent, child)) = &self.frames {
            transform = transform
                .with_many_parent_frame(std::iter::repeat_n(parent.as_str(), rows))
                .with_many_child_frame(std::iter::repeat_n(child.as_str(), rows));
        }
        let columns: Vec<SerializedComponentColumn> =
            transform.columns_of_unit_batches()?.collect();
        stream.send_columns(self.path.clone(), self.index.take_columns(), columns)
    }
}

/// What a [`LabelledColumn`] holds per element, and the archetype it is sent as.
pub(crate) trait LabelledElement: Sized {
    fn columns(
        elements: Vec<Self>,
        class_ids: Vec<u16>,
        lengths: Vec<usize>,
    ) -> rerun::SerializationResult<Vec<SerializedComponentColumn>>;
}

/// A 2D point (`Points2D`).
impl LabelledElement for [f32; 2] {
    fn columns(
        elements: Vec<Self>,
        class_ids: Vec<u16>,
        lengths: Vec<usize>,
    ) -> rerun::SerializationResult<Vec<SerializedComponentColumn>> {
        Ok(rerun::Points2D::new(elements)
            .with_class_ids(class_ids)
            .columns(lengths)?
            .collect())
    }
}

/// A 2D segment (`LineStrips2D` of two points each).
impl LabelledElement for [[f32; 2]; 2] {
    fn columns(
        elements: Vec<Self>,
        class_ids: Vec<u16>,
        lengths: Vec<usize>,
    ) -> rerun::SerializationResult<Vec<SerializedComponentColumn>> {
        Ok(rerun::LineStrips2D::new(elements)
            .with_class_ids(class_ids)
            .columns(lengths)?
            .collect())
    }
}

/// A variable number of elements per row, each labelled by its feature id
/// (class id), e.g. the features visible in one frame.
#[derive(Debug)]
pub(crate) struct LabelledColumn<E> {
    path: EntityPath,
    index: TimeIndex,
    elements: Vec<E>,
    class_ids: Vec<u16>,
    lengths: Vec<usize>,
}

/// The feature points of one frame.
pub(crate) type Points2DColumn = LabelledColumn<[f32; 2]>;
/// One segment per feature of one frame (current to desired position).
pub(crate) type Segments2DColumn = LabelledColumn<[[f32; 2]; 2]>;

impl<E: LabelledElement> LabelledColumn<E> {
    pub(crate) fn new(path: impl Into<EntityPath>) -> Self {
        Self {
            path: path.into(),
            index: TimeIndex::default(),
            elements: Vec::new(),
            class_ids: Vec::new(),
            lengths: Vec::new(),
        }
    }

    /// Appends one row of `(feature id, element)` pairs.
    pub(crate) fn push(
        &mut self,
        tick: i64,
        sim_time_s: f64,
        elements: impl IntoIterator<Item = (u16, E)>,
    ) {
        self.index.push(tick, sim_time_s);
        let before = self.elements.len();
        for (id, element) in elements {
            self.class_ids.push(id);
            self.elements.push(element);
        }
        self.lengths.push(self.elements.len() - before);
    }

    pub(crate) fn flush(&mut self, stream: &RecordingStream) -> RecordingStreamResult<()> {
        if self.index.len() == 0 {
            return Ok(());
        }
        let columns = E::columns(
            std::mem::take(&mut self.elements),
            std::mem::take(&mut self.class_ids),
            std::mem::take(&mut self.lengths),
        )?;
        stream.send_columns(self.path.clone(), self.index.take_columns(), columns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::readback::RecordingContents;
    use crate::test_support::{open_test_stream, temp_rrd};

    /// What goes into a column comes back out of the file, row by row, on both
    /// timelines: f64 scalars bit-exact, transforms at f32 precision.
    #[test]
    fn columns_round_trip_through_an_rrd_file() {
        let path = temp_rrd("columns");
        let stream = open_test_stream(&path);
        let mut scalars = ScalarColumn::new("errors/e_v", 3);
        let mut poses = TransformColumn::new("world/camera");
        let mut points = Points2DColumn::new("world/camera/image/features/current");
        let rows: Vec<(i64, f64, [f64; 3])> = (0..50)
            .map(|i| {
                (
                    10 * i,
                    i as f64 / 30.0,
                    [0.1 * i as f64, -1e-9 * i as f64, std::f64::consts::PI],
                )
            })
            .collect();
        for (k, &(tick, time, row)) in rows.iter().enumerate() {
            scalars.push(tick, time, &row);
            let pose = nalgebra::Isometry3::new(
                nalgebra::Vector3::new(row[0], 0.5, -0.25),
                nalgebra::Vector3::new(0.0, 0.0, 0.01 * k as f64),
            );
            poses.push(tick, time, &pose);
            // A varying number of visible features per row.
            points.push(
                tick,
                time,
                (0..(k % 5) as u16).map(|id| (id, [id as f32, 2.0 * id as f32])),
            );
            if k == 20 {
                // Several flushes make several chunks; read-back must merge them.
                scalars.flush(&stream).unwrap();
                poses.flush(&stream).unwrap();
                points.flush(&stream).unwrap();
            }
        }
        scalars.flush(&stream).unwrap();
        poses.flush(&stream).unwrap();
        points.flush(&stream).unwrap();
        drop(stream);

        let contents = RecordingContents::read(&path).unwrap();
        assert_eq!(contents.recording_count(), 1);
        assert!(
            contents.blueprint_chunk_count() > 0,
            "the blueprint is stored"
        );
        let series = contents.scalars("errors/e_v", crate::paths::TIMELINE_TICK);
        assert_eq!(series.len(), rows.len());
        for (sample, (tick, _, row)) in series.iter().zip(&rows) {
            assert_eq!(sample.time, *tick);
            assert_eq!(sample.values, row.to_vec());
        }
        // Duration timeline in nanoseconds.
        let by_time = contents.scalars("errors/e_v", crate::paths::TIMELINE_SIM_TIME);
        for (sample, (_, time, _)) in by_time.iter().zip(&rows) {
            assert_eq!(sample.time, (time * 1e9).round() as i64);
        }
        let translations = contents.component_samples::<rerun::components::Translation3D>(
            "world/camera",
            rerun::Transform3D::descriptor_translation().component,
            crate::paths::TIMELINE_TICK,
        );
        assert_eq!(translations.len(), rows.len());
        for (sample, (_, _, row)) in translations.iter().zip(&rows) {
            assert_eq!(sample.values.len(), 1);
            assert_eq!(sample.values[0].0.x(), row[0] as f32);
        }
        let positions = contents.component_samples::<rerun::components::Position2D>(
            "world/camera/image/features/current",
            rerun::Points2D::descriptor_positions().component,
            crate::paths::TIMELINE_TICK,
        );
        // Rows with zero points are still rows (an empty batch), so every tick is there.
        assert_eq!(positions.len(), rows.len());
        for (k, sample) in positions.iter().enumerate() {
            assert_eq!(sample.values.len(), k % 5);
        }
        let archetypes = contents.archetypes();
        assert!(archetypes["/world/camera"].contains("Transform3D"));
        assert!(archetypes["/errors/e_v"].contains("Scalars"));
        assert!(archetypes["/world/camera/image/features/current"].contains("Points2D"));
        std::fs::remove_file(path).unwrap();
    }
}
