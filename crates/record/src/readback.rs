//! Reading a recording back with Rerun's own decoder (`re_log_encoding`), for
//! tests (ours and users') that assert on what a run recorded.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};
use rerun::{Component, ComponentIdentifier, StoreKind, TimelineName};

/// Why a recording could not be read back.
#[derive(Debug, thiserror::Error)]
pub enum ReadBackError {
    /// The file cannot be opened.
    #[error("{path}: cannot open the recording: {source}")]
    Open {
        /// The `.rrd` file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Rerun's decoder refused the stream.
    #[error("{path}: not a valid .rrd stream: {message}")]
    Decode {
        /// The `.rrd` file.
        path: PathBuf,
        /// The decoder's message.
        message: String,
    },
}

/// The decoded data chunks of one `.rrd` file, recording store only (the
/// blueprint store is counted, not kept).
#[derive(Debug)]
pub struct RecordingContents {
    chunks: Vec<Chunk>,
    blueprint_chunks: usize,
    recording_ids: BTreeSet<String>,
}

/// One value of a time series: the time on the requested timeline and the batch.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample<T> {
    /// Time on the requested timeline (a sequence number, or nanoseconds for a
    /// duration timeline).
    pub time: i64,
    /// The batch logged at that time.
    pub values: Vec<T>,
}

impl RecordingContents {
    /// Decodes a whole `.rrd` file.
    pub fn read(path: impl AsRef<Path>) -> Result<Self, ReadBackError> {
        let path = path.as_ref();
        let file = std::fs::File::open(path).map_err(|source| ReadBackError::Open {
            path: path.to_owned(),
            source,
        })?;
        let decode_error = |message: String| ReadBackError::Decode {
            path: path.to_owned(),
            message,
        };
        let decoder = DecoderApp::decode_eager(std::io::BufReader::new(file))
            .map_err(|err| decode_error(err.to_string()))?;
        let mut contents = Self {
            chunks: Vec::new(),
            blueprint_chunks: 0,
            recording_ids: BTreeSet::new(),
        };
        for msg in decoder {
            let msg = msg.map_err(|err| decode_error(err.to_string()))?;
            let LogMsg::ArrowMsg(store_id, arrow_msg) = &msg else {
                continue;
            };
            match store_id.kind() {
                StoreKind::Blueprint => contents.blueprint_chunks += 1,
                StoreKind::Recording => {
                    contents
                        .recording_ids
                        .insert(store_id.recording_id().to_string());
                    contents.chunks.push(
                        Chunk::from_arrow_msg(arrow_msg)
                            .map_err(|err| decode_error(err.to_string()))?,
                    );
                }
            }
        }
        Ok(contents)
    }

    /// Number of distinct recordings in the file (a servo run writes exactly one).
    pub fn recording_count(&self) -> usize {
        self.recording_ids.len()
    }

    /// Number of blueprint chunks (non-zero when the file carries a layout).
    pub fn blueprint_chunk_count(&self) -> usize {
        self.blueprint_chunks
    }

    /// Every entity path that holds data, e.g. `/world/camera`.
    pub fn entity_paths(&self) -> BTreeSet<String> {
        self.chunks
            .iter()
            .map(|chunk| chunk.entity_path().to_string())
            .collect()
    }

    /// Entity path -> the archetypes (short names, e.g. `Transform3D`) logged there.
    pub fn archetypes(&self) -> BTreeMap<String, BTreeSet<String>> {
        let mut map: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for chunk in &self.chunks {
            let entry = map.entry(chunk.entity_path().to_string()).or_default();
            entry.extend(
                chunk
                    .component_descriptors()
                    .filter_map(|descriptor| descriptor.archetype)
                    .map(|name| name.short_name().to_owned()),
            );
        }
        map
    }

    /// All values of one component at one entity, sorted by time on `timeline`
    /// (static data comes first, at `i64::MIN`).
    pub fn component_samples<C: Component>(
        &self,
        entity_path: &str,
        component: ComponentIdentifier,
        timeline: &str,
    ) -> Vec<Sample<C>> {
        let wanted = rerun::EntityPath::from(entity_path);
        let mut samples: Vec<Sample<C>> = Vec::new();
        // An empty timeline name matches nothing (TimelineName is non-empty).
        let Ok(timeline) = TimelineName::try_new(timeline) else {
            return samples;
        };
        for chunk in self
            .chunks
            .iter()
            .filter(|chunk| *chunk.entity_path() == wanted)
        {
            let times = chunk.iter_component_indices(timeline, component);
            let values = chunk.iter_component::<C>(component);
            samples.extend(times.zip(values).map(|((time, _row), batch)| Sample {
                time: time.as_i64(),
                values: batch.to_vec(),
            }));
        }
        samples.sort_by_key(|sample| sample.time);
        samples
    }

    /// The `Scalars` series at one entity, sorted by time on `timeline`.
    pub fn scalars(&self, entity_path: &str, timeline: &str) -> Vec<Sample<f64>> {
        self.component_samples::<rerun::components::Scalar>(
            entity_path,
            rerun::Scalars::descriptor_scalars().component,
            timeline,
        )
        .into_iter()
        .map(|sample| Sample {
            time: sample.time,
            values: sample
                .values
                .into_iter()
                .map(|scalar| scalar.0 .0)
                .collect(),
        })
        .collect()
    }

    /// The media type of every `EncodedImage` at one entity, sorted by time on `timeline`.
    pub fn encoded_image_media_types(
        &self,
        entity_path: &str,
        timeline: &str,
    ) -> Vec<(i64, String)> {
        self.component_samples::<rerun::components::MediaType>(
            entity_path,
            rerun::EncodedImage::descriptor_media_type().component,
            timeline,
        )
        .into_iter()
        .flat_map(|sample| {
            sample
                .values
                .into_iter()
                .map(move |media| (sample.time, media.as_str().to_owned()))
        })
        .collect()
    }

    /// The `TextLog` entries at one entity, sorted by time on `timeline`.
    pub fn text_log(&self, entity_path: &str, timeline: &str) -> Vec<(i64, String)> {
        self.component_samples::<rerun::components::Text>(
            entity_path,
            rerun::TextLog::descriptor_text().component,
            timeline,
        )
        .into_iter()
        .flat_map(|sample| {
            sample
                .values
                .into_iter()
                .map(move |text| (sample.time, text.as_str().to_owned()))
        })
        .collect()
    }

    /// The named frames of every row of the `Transform3D` at one entity, sorted
    /// by time on `timeline`: `(time, parent_frame, child_frame)`, `None` where
    /// the row leaves a frame implicit (the entity's, or its parent entity's).
    pub fn transform_frames(
        &self,
        entity_path: &str,
        timeline: &str,
    ) -> Vec<(i64, Option<String>, Option<String>)> {
        let frames = |component| -> BTreeMap<i64, String> {
            self.component_samples::<rerun::components::TransformFrameId>(
                entity_path,
                component,
                timeline,
            )
            .into_iter()
            .filter_map(|s| Some((s.time, s.values.first()?.as_str().to_owned())))
            .collect()
        };
        let mut parents = frames(rerun::Transform3D::descriptor_parent_frame().component);
        let mut children = frames(rerun::Transform3D::descriptor_child_frame().component);
        self.component_samples::<rerun::components::Translation3D>(
            entity_path,
            rerun::Transform3D::descriptor_translation().component,
            timeline,
        )
        .into_iter()
        .map(|s| (s.time, parents.remove(&s.time), children.remove(&s.time)))
        .collect()
    }

    /// The frame a `CoordinateFrame` puts one entity's data in, if one is logged
    /// (the last one on `timeline`).
    pub fn coordinate_frame(&self, entity_path: &str, timeline: &str) -> Option<String> {
        self.component_samples::<rerun::components::TransformFrameId>(
            entity_path,
            rerun::CoordinateFrame::descriptor_frame().component,
            timeline,
        )
        .pop()?
        .values
        .first()
        .map(|frame| frame.as_str().to_owned())
    }

    /// Does any chunk at `entity_path` (with or without the leading `/`) carry archetype `A`?
    pub fn has_archetype<A: rerun::Archetype>(&self, entity_path: &str) -> bool {
        let key = rerun::EntityPath::from(entity_path).to_string();
        self.archetypes()
            .get(&key)
            .is_some_and(|names| names.contains(A::name().short_name()))
    }
}
