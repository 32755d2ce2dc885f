/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Python bindings: DRR rendering and the phantom cases.
#include "spineregPythonCommon.h"

namespace spinereg_python
{
void
BindDRR(py::module_ & m)
{
  using View = itk::XRayViewGeometry;
  // ---------------------------------------------------------------- DRR
  m.def(
    "_render_drr",
    [](const PyImage &                ct,
       const View &                   view,
       const std::optional<PyRigid> & transform,
       const std::string &            method,
       std::optional<double>          step,
       std::optional<double>          threshold,
       double                         muWater,
       unsigned int                   threads) {
      // As `spinereg drr`: the same options, checks and call.
      auto *     image = As<CTImageType>(ct, "ct");
      DRROptions options;
      options.Method = CheckInput([&] { return DRRMethodFromString(method); });
      if (step && !(*step > 0.0))
        throw py::value_error("step must be a positive length in mm");
      options.Step = step ? *step : 0.0;
      if (threshold)
      {
        options.UseThreshold = true;
        options.Threshold = *threshold;
      }
      if (!(muWater > 0.0))
        throw py::value_error("mu_water must be positive");
      options.MuWater = muWater;
      options.NumberOfThreads = threads;
      ProjectionImageType::Pointer drr;
      {
        py::gil_scoped_release nogil;
        drr = RenderDRR(image, view, OptionalRigid(transform), options);
      }
      const float * p = drr->GetBufferPointer();
      const float   maximum = *std::max_element(p, p + drr->GetBufferedRegion().GetNumberOfPixels());
      if (!(maximum > 0.0f))
        throw std::runtime_error("the view does not see the CT: every ray misses it or crosses only air "
                                 "(check the view geometry and the transform)");
      return PyImage::Wrap(drr.GetPointer());
    },
    "ct"_a,
    "view"_a,
    "transform"_a = py::none(),
    "method"_a = "siddon",
    "step"_a = py::none(),
    "threshold"_a = py::none(),
    "mu_water"_a = 0.02,
    "threads"_a = 0u);
}

void
BindPhantom(py::module_ & m)
{
  // ---------------------------------------------------------------- phantom
  py::class_<PhantomCaseOptions>(m, "PhantomCaseOptions")
    .def(py::init<>())
    .def_readwrite("seed", &PhantomCaseOptions::Seed)
    .def_readwrite("levels", &PhantomCaseOptions::Levels)
    .def_readwrite("curvature_degrees", &PhantomCaseOptions::CurvatureDegrees)
    .def_readwrite("perturb_mm", &PhantomCaseOptions::PerturbMM)
    .def_readwrite("perturb_degrees", &PhantomCaseOptions::PerturbDegrees)
    .def_readwrite("curve_change_degrees", &PhantomCaseOptions::CurveChangeDegrees)
    .def_readwrite("curve_change_jitter_degrees", &PhantomCaseOptions::CurveChangeJitterDegrees)
    .def_readwrite("global_mm", &PhantomCaseOptions::GlobalMM)
    .def_readwrite("global_degrees", &PhantomCaseOptions::GlobalDegrees)
    .def_readwrite("preset", &PhantomCaseOptions::Preset)
    .def_readwrite("noise_sigma_hu", &PhantomCaseOptions::NoiseSigmaHU)
    .def_readwrite("detector_size", &PhantomCaseOptions::DetectorSize)
    .def_readwrite("detector_spacing_mm", &PhantomCaseOptions::DetectorSpacingMM)
    .def_readwrite("source_to_isocenter_distance", &PhantomCaseOptions::SourceToIsocenterDistance)
    .def_readwrite("source_to_detector_distance", &PhantomCaseOptions::SourceToDetectorDistance)
    .def_readwrite("tube_voltage_kvp", &PhantomCaseOptions::TubeVoltageKVp)
    .def_readwrite("photons_per_pixel", &PhantomCaseOptions::PhotonsPerPixel)
    .def_readwrite("scatter_to_primary_ratio", &PhantomCaseOptions::ScatterToPrimaryRatio)
    .def_readwrite("detector_blur_sigma_mm", &PhantomCaseOptions::DetectorBlurSigmaMM)
    .def_readwrite("material_spacing_mm", &PhantomCaseOptions::MaterialSpacingMM)
    .def_readwrite("ct_crop_margin_mm", &PhantomCaseOptions::CTCropMarginMM)
    .def_readwrite("number_of_work_units", &PhantomCaseOptions::NumberOfWorkUnits);
  m.def(
    "_write_phantom_case",
    [](const std::string & dir, PhantomCaseOptions options, bool ultrasound, py::object progress) {
      // As `spinereg phantom`: the case, then (unless no_ultrasound) its ultrasound.
      const Progress report(progress);
      options.Progress = [&report](const std::string & stage, double f) { report(stage, f); };
      py::gil_scoped_release nogil;
      WritePhantomCase(dir, options);
      if (ultrasound)
      {
        report("ultrasound", 0.0);
        UltrasoundCaseOptions us;
        us.NumberOfWorkUnits = options.NumberOfWorkUnits;
        WriteUltrasoundCase(dir, options, us);
        report("ultrasound", 1.0);
      }
    },
    "directory"_a,
    "options"_a,
    "ultrasound"_a = true,
    "progress"_a = py::none());
}

} // namespace spinereg_python
