//! What `execute --scene` does to the simulated world: the grasped objects move with the arm,
//! the changed scene is written for a next interaction, and the after-dataset is rendered from
//! it. A build without the `sim` feature has no simulator: there `SimulatedWorld` has no value,
//! and asking for one is an error that says so (a real robot's run needs none of this).

use std::path::Path;

use glam::Vec3;

use super::StageError;

#[cfg(feature = "sim")]
pub use with_sim::SimulatedWorld;
#[cfg(not(feature = "sim"))]
pub use without_sim::SimulatedWorld;

#[cfg(feature = "sim")]
mod with_sim {
    use super::*;
    use crate::robot::NothingHeld;
    use crate::robot::world_update::{apply_displacement, moved_objects};
    use crate::world::Scene;
    use crate::world::synth::{SynthSettings, render_dataset};

    /// The scene that `execute --scene` changes.
    pub struct SimulatedWorld(Scene);

    impl SimulatedWorld {
        pub fn load(scene: &Path) -> Result<Self, StageError> {
            Ok(Self(Scene::load(scene)?))
        }

        /// Moves the objects held by a grasp at `grasp_centre` by `d` (metres, in the table
        /// plane); returns their ids, or why no object is held there.
        pub fn move_grasped(
            &mut self,
            grasp_centre: Vec3,
            d: Vec3,
        ) -> Result<Vec<u16>, NothingHeld> {
            let scene = &mut self.0;
            let moved = moved_objects(scene, grasp_centre, 0.03)?;
            let ids = moved.iter().map(|&i| scene.objects[i].spec.id).collect();
            apply_displacement(scene, &moved, d);
            Ok(ids)
        }

        /// Renders the changed scene into the dataset `out`: as noisy as `before` was made
        /// (its recorded source) with a fresh seed, or the scene's defaults without one.
        pub fn render_after(
            &self,
            before: Option<&crate::data::Dataset>,
            seed: u64,
            out: &Path,
            overwrite: bool,
        ) -> Result<(), StageError> {
            let scene = &self.0;
            let synth = match before.and_then(|b| Some((b, b.meta.ingrid.source.as_ref()?))) {
                Some((b, source)) => {
                    let s = SynthSettings::from_source(
                        &crate::data::RenderSource::of(source),
                        scene,
                        b.frames.first().map_or(256, |f| f.camera.intrinsics.w),
                    );
                    SynthSettings {
                        seed: s.seed.wrapping_add(1).wrapping_add(seed),
                        ..s
                    }
                }
                None => SynthSettings {
                    seed,
                    ..SynthSettings::for_scene(scene)
                },
            };
            render_dataset(scene, &synth, out, overwrite, &|_, _| {})?;
            Ok(())
        }

        /// Writes the changed scene as a scene file (absolute mesh paths).
        pub fn write(&self, path: &Path) -> Result<(), StageError> {
            super::super::write_json(path, &self.0.file_with_absolute_paths())
        }
    }
}

#[cfg(not(feature = "sim"))]
mod without_sim {
    use super::*;
    use crate::robot::NothingHeld;

    /// No simulated world in this build: the type has no value.
    pub enum SimulatedWorld {}

    impl SimulatedWorld {
        pub fn load(scene: &Path) -> Result<Self, StageError> {
            Err(StageError::Settings(format!(
                "--scene {}: this build has no simulator (built without the `sim` feature); \
                 execute plans the action and writes the trajectory without one",
                scene.display()
            )))
        }

        pub fn move_grasped(&mut self, _: Vec3, _: Vec3) -> Result<Vec<u16>, NothingHeld> {
            match *self {}
        }

        pub fn render_after(
            &self,
            _: Option<&crate::data::Dataset>,
            _: u64,
            _: &Path,
            _: bool,
        ) -> Result<(), StageError> {
            match *self {}
        }

        pub fn write(&self, _: &Path) -> Result<(), StageError> {
            match *self {}
        }
    }
}
