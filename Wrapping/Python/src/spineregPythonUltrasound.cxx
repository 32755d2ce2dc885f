/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Python bindings: the rigid and groupwise ultrasound registrations.
#include "spineregPythonCommon.h"

namespace spinereg_python
{
void
BindUltrasoundRegistration(py::module_ & m)
{
  // ---------------------------------------------------------------- ultrasound, rigid
  using UO = UltrasoundRigidRegistrationOptions;
  py::enum_<UO::OptimizerType>(m, "UltrasoundOptimizer")
    .value("CMAES", UO::OptimizerType::CMAES)
    .value("ONE_PLUS_ONE", UO::OptimizerType::OnePlusOne);
  py::enum_<UO::MeasureType>(m, "UltrasoundMeasure")
    .value("SIMULATION", UO::MeasureType::Simulation)
    .value("SIMULATION_PATCHES", UO::MeasureType::SimulationPatches)
    .value("PATCHES", UO::MeasureType::IntensityGradientPatches)
    .value("BEAM_PATCHES", UO::MeasureType::IntensityGradientBeamPatches);
  // The entry points of register_us's modes take the same arguments.
  const auto defRegister = [&m](const char * name, auto function) {
    m.def(name, function, "ct"_a, "us"_a, "beam_direction"_a, "labels"_a, "init"_a, "options"_a, "progress"_a);
  };
  py::class_<UO> rigidOptions(m, "UltrasoundRigidRegistrationOptions", "RegisterUltrasoundRigid's settings.");
  BindUltrasoundOptionFields(rigidOptions);
  rigidOptions.def_readwrite("iterations_per_level", &UO::IterationsPerLevel)
    .def_readwrite("initial_translation_radius", &UO::InitialTranslationRadius)
    .def_readwrite("initial_rotation_radius", &UO::InitialRotationRadius)
    .def_readwrite("level_radius_factor", &UO::LevelRadiusFactor)
    .def_readwrite("optimizer", &UO::Optimizer)
    .def_readwrite("search_range_radians", &UO::SearchRangeRadians)
    .def_readwrite("population_per_level", &UO::PopulationPerLevel)
    .def_readwrite("first_level_runs", &UO::FirstLevelRuns)
    .def_readwrite("check_neighbouring_levels", &UO::CheckNeighbouringLevels)
    .def_readwrite("neighbouring_level_evaluations", &UO::NeighbouringLevelEvaluations)
    .def_readwrite("rotate_about_field_of_view", &UO::RotateAboutFieldOfView)
    .def_readwrite("crop_margin_mm", &UO::CropMarginMM)
    .def_readwrite("coarse_smoothing_factor", &UO::CoarseSmoothingFactor)
    .def_readwrite("shrink_ct_for_coarse_levels", &UO::ShrinkCTForCoarseLevels);

  using UR = UltrasoundRigidRegistrationResult;
  py::class_<UR> rigidResult(
    m, "UltrasoundRigidRegistrationResult", "What register_us(mode=\"rigid\") returns (-LC2 values).");
  BindResultFields(rigidResult);
  BindRigidResultFields(rigidResult);
  rigidResult.def_readonly("level_shift", &UR::LevelShift);

  defRegister("_register_us_rigid", &RegisterUltrasoundWith<UO, UR, &RegisterUltrasoundRigid>);

  // ---------------------------------------------------------------- ultrasound, groupwise
  using GO = UltrasoundGroupwiseRegistrationOptions;
  py::class_<GO> groupwiseOptions(
    m, "UltrasoundGroupwiseRegistrationOptions", "RegisterUltrasoundGroupwise's settings.");
  BindUltrasoundOptionFields(groupwiseOptions);
  groupwiseOptions.def_readwrite("rigid", &GO::Rigid)
    .def_readwrite("rigid_initialization", &GO::RigidInitialization)
    .def_readwrite("sigma", &GO::Sigma)
    .def_readwrite("sigma_scale_per_level", &GO::SigmaScalePerLevel)
    .def_readwrite("level_spacing_mm", &GO::LevelSpacingMM)
    .def_readwrite("rigid_level_spacing_mm", &GO::RigidLevelSpacingMM)
    .def_readwrite("initial_sigma_mm", &GO::InitialSigmaMM)
    .def_readwrite("initial_sigma_degrees", &GO::InitialSigmaDegrees)
    .def_readwrite("search_range_degrees", &GO::SearchRangeDegrees)
    .def_readwrite("population_size", &GO::PopulationSize)
    .def_readwrite("runs_per_level", &GO::RunsPerLevel)
    .def_readwrite("depth_check_shifts_mm", &GO::DepthCheckShiftsMM)
    .def_readwrite("keep_unsupported_vertebrae_at_rigid", &GO::KeepUnsupportedVertebraeAtRigid)
    .def_readwrite("soft_tissue_background", &GO::SoftTissueBackground)
    .def_readwrite("tissue_shell_mm", &GO::TissueShellMM)
    .def_readwrite("box_margin_mm", &GO::BoxMarginMM);

  using GR = UltrasoundGroupwiseRegistrationResult;
  py::class_<GR> groupwiseResult(
    m, "UltrasoundGroupwiseRegistrationResult", "What register_us(mode=\"groupwise\") returns (-BCLC2).");
  BindResultFields(groupwiseResult);
  groupwiseResult.def_property_readonly("rigid", [](const GR & r) { return NewRigid(r.Rigid); })
    .def_property_readonly(
      "vertebrae",
      [](const GR & r) { return VertebraTransforms(r.Vertebrae); },
      "{label: RigidTransform}: one world-to-CT pose per vertebra.")
    .def_property_readonly("matrices",
                           [](const GR & r) {
                             std::map<int, py::array_t<double>> out;
                             for (const auto & kv : VertebraTransforms(r.Vertebrae))
                               out[kv.first] = RigidMatrix(kv.second);
                             return out;
                           })
    .def_readonly("rigid_seconds", &GR::RigidSeconds)
    .def_readonly("lc2_initial", &GR::LC2Initial)
    .def_readonly("lc2_final", &GR::LC2Final)
    .def_readonly("energy_initial", &GR::EnergyInitial)
    .def_readonly("energy_final", &GR::EnergyFinal)
    .def_readonly("groupwise_seconds", &GR::GroupwiseSeconds)
    .def_readonly("depth_shift_mm", &GR::DepthShiftMM)
    .def_readonly("vertebrae_kept_at_rigid", &GR::VertebraeKeptAtRigid)
    .def(
      "write_transforms",
      [](const GR & r, const std::string & dir) {
        // As `spinereg register-us --mode groupwise --out DIR`.
        MakeDirectories(dir);
        WriteTransformAtomic(r.Rigid, dir + "/rigid.tfm");
        r.Vertebrae->WriteTransforms(dir);
      },
      "directory"_a,
      "Writes DIR/rigid.tfm and DIR/vertebra_<label>.tfm.");

  defRegister("_register_us_groupwise", &RegisterUltrasoundWith<GO, GR, &RegisterUltrasoundGroupwise>);
}

} // namespace spinereg_python
