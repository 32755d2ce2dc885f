/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Python bindings: the radiative-Gaussian route.
#include "spineregPythonCommon.h"

namespace spinereg_python
{
void
BindGaussianRegistration(py::module_ & m)
{
  using View = itk::XRayViewGeometry;
  // ---------------------------------------------------------------- Gaussian route
  py::class_<itk::PriorRefinementOptions>(m, "PriorRefinementOptions", "The reconstruction's settings.")
    .def(py::init<>())
    .def_readwrite("target_pixel_mm", &itk::PriorRefinementOptions::TargetPixelMM)
    .def_readwrite("roi_margin_mm", &itk::PriorRefinementOptions::RoiMarginMM)
    .def_readwrite("pose_iterations", &itk::PriorRefinementOptions::PoseIterations)
    .def_readwrite("pose_measure", &itk::PriorRefinementOptions::PoseMeasure)
    .def_readwrite("pose_rounds", &itk::PriorRefinementOptions::PoseRounds)
    .def_readwrite("pose_start_iterations", &itk::PriorRefinementOptions::PoseStartIterations)
    .def_readwrite("refine_iterations", &itk::PriorRefinementOptions::RefineIterations);
  py::class_<Rigid3DRegistrationOptions>(m, "Rigid3DRegistrationOptions", "The 3D/3D registration's settings.")
    .def(py::init<>())
    .def_readwrite("metric", &Rigid3DRegistrationOptions::Metric)
    .def_readwrite("iterations", &Rigid3DRegistrationOptions::Iterations)
    .def_readwrite("learning_rate", &Rigid3DRegistrationOptions::LearningRate)
    .def_readwrite("minimum_step_length", &Rigid3DRegistrationOptions::MinimumStepLength)
    .def_readwrite("shrink_factors", &Rigid3DRegistrationOptions::ShrinkFactors)
    .def_readwrite("smoothing_sigmas_mm", &Rigid3DRegistrationOptions::SmoothingSigmasMM)
    .def_readwrite("sampling_percentage", &Rigid3DRegistrationOptions::SamplingPercentage);
  using GSO = GaussianRegistrationOptions;
  py::class_<GSO>(m, "GaussianRegistrationOptions", "RegisterGaussian's settings.")
    .def(py::init<>())
    .def_readwrite("reconstruction", &GSO::Reconstruction)
    .def_readwrite("registration", &GSO::Registration)
    .def_readwrite("reconstruction_spacing", &GSO::ReconstructionSpacing)
    .def_readwrite("initialize_from_reconstruction", &GSO::InitializeFromReconstruction);

  using GSR = GaussianRegistrationResult;
  py::class_<GSR> gaussianResult(m, "GaussianRegistrationResult", "What register_gaussian returns.");
  BindResultFields(gaussianResult);
  BindRigidResultFields(gaussianResult);
  gaussianResult
    .def_property_readonly("reconstruction_transform",
                           [](const GSR & r) { return NewRigid(r.ReconstructionTransform); })
    .def_property_readonly("reconstruction", [](const GSR & r) { return PyImage::Wrap(r.Reconstruction.GetPointer()); })
    .def_readonly("prior_seconds", &GSR::PriorSeconds)
    .def_readonly("reconstruction_seconds", &GSR::ReconstructionSeconds)
    .def_readonly("registration_seconds", &GSR::RegistrationSeconds)
    .def_readonly("prior_psnr", &GSR::PriorPSNR)
    .def_readonly("prior_ssim", &GSR::PriorSSIM)
    .def_readonly("number_of_gaussians", &GSR::NumberOfGaussians)
    .def_readonly("projection_ssim", &GSR::ProjectionSSIM)
    .def_readonly("reconstruction_history", &GSR::ReconstructionHistory)
    .def_readonly("reconstruction_history_level_starts", &GSR::ReconstructionHistoryLevelStarts);

  m.def(
    "_register_gaussian",
    [](const PyImage &                ct,
       const PyImage &                labels,
       const py::object &             level,
       const std::vector<PyImage> &   xrays,
       const std::vector<View> &      views,
       const std::optional<PyRigid> & init,
       GSO                            options,
       const std::string &            priorFile,
       unsigned int                   threads,
       py::object                     progress) {
      // As `spinereg register-gaussian`: prior and 3D/3D target once, then the route.
      auto *    c = CheckedCT(ct);
      auto *    l = CheckedLabels(labels, c);
      const int lv = ResolveLevel(l, level);
      if (lv == 0)
        throw py::value_error("register_gaussian needs a level (the vertebra)");
      auto x = CheckedXRays(xrays, views);
      if (x.size() != 2)
        throw py::value_error("register_gaussian needs exactly two views (AP and lateral)");
      if (options.Reconstruction.PoseMeasure != "gradient" && options.Reconstruction.PoseMeasure != "intensity")
        throw py::value_error("pose_measure must be \"gradient\" or \"intensity\"");
      if (threads > 0)
        itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads(threads);
      const Progress         report(progress);
      py::gil_scoped_release nogil;
      report("prior", 0.0);
      const auto prep = PrepareGaussianVertebra(c, l, lv, options, priorFile);
      options.Prior = prep.Prior;
      options.Target = prep.Target.GetPointer();
      report("register", 0.0);
      options.Progress = report.Library();
      auto result = RegisterGaussian(c, l, lv, x, views, OptionalRigid(init), options);
      report.Rethrow();
      result.PriorSeconds = prep.Seconds;
      result.PriorPSNR = prep.PriorPSNR;
      result.PriorSSIM = prep.PriorSSIM;
      report("done", 1.0);
      return result;
    },
    "ct"_a,
    "labels"_a,
    "level"_a,
    "xrays"_a,
    "views"_a,
    "init"_a,
    "options"_a,
    "prior_file"_a,
    "threads"_a,
    "progress"_a);
}

} // namespace spinereg_python
