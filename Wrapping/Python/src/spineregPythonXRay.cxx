/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Python bindings: the X-ray registration.
#include "spineregPythonCommon.h"

namespace spinereg_python
{
void
BindXRayRegistration(py::module_ & m)
{
  using View = itk::XRayViewGeometry;
  // ---------------------------------------------------------------- X-ray registration
  py::enum_<GradientSimilarityEnum>(m, "GradientSimilarity")
    .value("GRADIENT_CORRELATION", GradientSimilarityEnum::GradientCorrelation)
    .value("GRADIENT_DIFFERENCE", GradientSimilarityEnum::GradientDifference)
    .value("PATTERN_INTENSITY", GradientSimilarityEnum::PatternIntensity);
  using XO = XRayRegistrationOptions;
  py::class_<XO>(m, "XRayRegistrationOptions", "RegisterXRay's settings (itkSpineRegXRayRegistration.h).")
    .def(py::init<>())
    .def_readwrite("window_minimum_hu", &XO::WindowMinimumHU)
    .def_readwrite("window_maximum_hu", &XO::WindowMaximumHU)
    .def_readwrite("mu_water", &XO::MuWater)
    .def_readwrite("significant_voxel_fraction", &XO::SignificantVoxelFraction)
    .def_readwrite("coarse_significant_voxel_fraction", &XO::CoarseSignificantVoxelFraction)
    .def_readwrite("mask_dilation_radius", &XO::MaskDilationRadius)
    .def_readwrite("similarity", &XO::Similarity)
    .def_readwrite("step_length_mm", &XO::StepLengthMM)
    .def_readwrite("coarse_render_step_factor", &XO::CoarseRenderStepFactor)
    .def_readwrite("smoothing_sigma_mm", &XO::SmoothingSigmaMM)
    .def_readwrite("coarse_pixel_mm", &XO::CoarsePixelMM)
    .def_readwrite("fine_pixel_mm", &XO::FinePixelMM)
    .def_readwrite("vgr_fine_pixel_mm", &XO::VGRFinePixelMM)
    .def_readwrite("vgr_fine_step_factor", &XO::VGRFineStepFactor)
    .def_readwrite("vgr_minimum_step", &XO::VGRMinimumStep)
    .def_readwrite("initial_step", &XO::InitialStep)
    .def_readwrite("wide_schedule_extent_mm", &XO::WideScheduleExtentMM)
    .def_readwrite("first_stage_extra_starts", &XO::FirstStageExtraStarts)
    .def_readwrite("single_view_first_stage_extra_starts", &XO::SingleViewFirstStageExtraStarts)
    .def_readwrite("check_neighbouring_levels", &XO::CheckNeighbouringLevels)
    .def_readwrite("rounds", &XO::Rounds)
    .def_readwrite("first_stage_start_offset", &XO::FirstStageStartOffset)
    .def_readwrite("cmaes_first_stage", &XO::CMAESFirstStage)
    .def_readwrite("pattern_moves", &XO::PatternMoves)
    .def_readwrite("minimum_step", &XO::MinimumStep)
    .def_readwrite("maximum_evaluations", &XO::MaximumEvaluations)
    .def_readwrite("number_of_threads", &XO::NumberOfThreads)
    .def_readwrite("cmaes_population_size", &XO::CMAESPopulationSize)
    .def_readwrite("seed", &XO::Seed);

  py::class_<PyXRayResult>(m, "XRayRegistrationResult", "What register_xray returns (the --report fields).")
    .def_property_readonly("transform", [](const PyXRayResult & r) { return NewRigid(r.Result.Transform); })
    .def_property_readonly("matrix", [](const PyXRayResult & r) { return RigidMatrix(NewRigid(r.Result.Transform)); })
    .def_property_readonly("metric_initial", [](const PyXRayResult & r) { return r.Result.MetricInitial; })
    .def_property_readonly("metric_final", [](const PyXRayResult & r) { return r.Result.MetricFinal; })
    .def_property_readonly("evaluations", [](const PyXRayResult & r) { return r.Result.Evaluations; })
    .def_property_readonly("seconds", [](const PyXRayResult & r) { return r.Result.Seconds; })
    .def_property_readonly("preprocessing_seconds",
                           [](const PyXRayResult & r) { return r.Result.PreprocessingSeconds; })
    .def_property_readonly("cpu_seconds", [](const PyXRayResult & r) { return r.Result.CPUSeconds; })
    .def_property_readonly("converged", [](const PyXRayResult & r) { return r.Result.Converged; })
    .def_property_readonly("stop_reason", [](const PyXRayResult & r) { return r.Result.StopReason; })
    .def_property_readonly("history", [](const PyXRayResult & r) { return r.Result.History; })
    .def_property_readonly("history_stage_starts", [](const PyXRayResult & r) { return r.Result.HistoryStageStarts; })
    .def_property_readonly("number_of_significant_voxels",
                           [](const PyXRayResult & r) { return r.Result.NumberOfSignificantVoxels; })
    .def_property_readonly("depth_weakly_determined",
                           [](const PyXRayResult & r) { return r.Result.DepthWeaklyDetermined; })
    .def_property_readonly("level_shift", [](const PyXRayResult & r) { return r.Result.LevelShift; })
    .def(
      "write_tfm",
      [](const PyXRayResult & r, const std::string & path) { WriteTransformAtomic(r.Result.Transform, path); },
      "path"_a)
    .def(
      "to_json",
      [](const PyXRayResult & r) { return XRayRegistrationResultToJSON(r.Result, r.Method); },
      "The --report JSON of `spinereg register-xray`.");

  m.def(
    "_register_xray",
    [](const PyImage &                 ct,
       const std::vector<PyImage> &    xrays,
       const std::vector<View> &       views,
       const std::string &             method,
       const std::string &             optimizer,
       const std::optional<PyImage> &  labels,
       const py::object &              level,
       const std::optional<PyRigid> &  init,
       const XRayRegistrationOptions & options,
       py::object                      progress) {
      // As `spinereg register-xray` (one process): PrepareXRayCT, then RegisterXRay.
      auto *         c = CheckedCT(ct);
      auto *         l = CheckedLabels(labels, c);
      const int      lv = ResolveLevel(l, level);
      auto           x = CheckedXRays(xrays, views);
      const auto     m = CheckInput([&] { return XRayRegistrationMethodFromString(method); });
      const auto     o = CheckInput([&] { return XRayOptimizerFromString(optimizer); });
      const Progress report(progress);
      PyXRayResult   out{ {}, m };
      {
        py::gil_scoped_release nogil;
        report("prepare", 0.0);
        const auto prepared =
          PrepareXRayCT(c, l, lv, options, m == XRayRegistrationMethodEnum::VRT, m == XRayRegistrationMethodEnum::VGR);
        report("register", 0.0);
        auto withProgress = options;
        withProgress.Progress = report.Library();
        out.Result = RegisterXRay(prepared, x, views, m, o, OptionalRigid(init), withProgress);
        out.Result.PreprocessingSeconds = prepared.Seconds;
        out.Result.Seconds += prepared.Seconds;
        report("done", 1.0);
      }
      report.Rethrow();
      return out;
    },
    "ct"_a,
    "xrays"_a,
    "views"_a,
    "method"_a,
    "optimizer"_a,
    "labels"_a,
    "level"_a,
    "init"_a,
    "options"_a,
    "progress"_a);
}

} // namespace spinereg_python
