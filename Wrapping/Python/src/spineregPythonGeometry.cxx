/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Python bindings: rigid transforms, label maps and truth, X-ray view geometry.
#include "spineregPythonCommon.h"

namespace spinereg_python
{
void
BindTransformsAndLabels(py::module_ & m)
{
  // ---------------------------------------------------------------- RigidTransform
  py::class_<PyRigid>(m, "RigidTransform", "A rigid world-to-CT pose (itk::Euler3DTransform): p_ct = T(p_world).")
    .def(py::init([]() { return PyRigid{ RigidTransformType::New() }; }), "The identity.")
    .def_static("from_matrix",
                &RigidFromMatrix,
                "matrix"_a,
                "center"_a = std::array<double, 3>{ { 0, 0, 0 } },
                "From a 4x4 matrix [R t; 0 1].")
    .def_static(
      "from_parameters",
      [](const std::array<double, 3> & center,
         const std::array<double, 3> & angles,
         const std::array<double, 3> & translation) {
        return PyRigid{ MakeRigidTransform(
          ToPoint(center), angles[0], angles[1], angles[2], translation[0], translation[1], translation[2]) };
      },
      "center"_a,
      "angles"_a,
      "translation"_a,
      "Euler angles (radians, ITK's ZXY order) and translation (mm) about a centre.")
    .def_static(
      "read",
      [](const std::string & path) { return PyRigid{ ReadRigidTransform(path) }; },
      "path"_a,
      "Reads any rigid ITK transform file (.tfm, .h5, .mat).")
    .def(
      "write",
      [](const PyRigid & r, const std::string & path) { WriteTransformAtomic(r.T, path); },
      "path"_a,
      "Writes an ITK transform file (.tfm, .h5, .mat) atomically.")
    .def_property_readonly("matrix", &RigidMatrix, "4x4 world-to-CT matrix [R t; 0 1] (p_ct = R p + t).")
    .def_property_readonly("center", [](const PyRigid & r) { return ToArray3(r.T->GetCenter()); })
    .def_property_readonly("angles",
                           [](const PyRigid & r) {
                             return std::array<double, 3>{ { r.T->GetAngleX(), r.T->GetAngleY(), r.T->GetAngleZ() } };
                           })
    .def_property_readonly("translation", [](const PyRigid & r) { return ToArray3(r.T->GetTranslation()); })
    .def(
      "transform_point",
      [](const PyRigid & r, const std::array<double, 3> & p) { return ToArray3(r.T->TransformPoint(ToPoint(p))); },
      "point"_a)
    .def("inverse", [](const PyRigid & r) { return PyRigid{ InvertRigid(r.T) }; })
    .def(
      "compose",
      [](const PyRigid & a, const PyRigid & b) { return PyRigid{ ComposeRigid(a.T, b.T) }; },
      "other"_a,
      "self o other (other applied first), about other's centre.")
    .def("__repr__", [](const PyRigid & r) {
      std::ostringstream s;
      s << "<spinereg.RigidTransform angles (" << r.T->GetAngleX() << ", " << r.T->GetAngleY() << ", "
        << r.T->GetAngleZ() << ") rad, translation " << r.T->GetTranslation() << " mm, center " << r.T->GetCenter()
        << ">";
      return s.str();
    });

  m.def(
    "rigid_pose_error",
    [](const PyRigid & estimate, const PyRigid & truth, const std::array<double, 3> & reference) {
      const auto e = ComputeRigidPoseError(estimate.T, truth.T, ToPoint(reference));
      return py::make_tuple(e.TranslationMM, e.RotationDegrees);
    },
    "estimate"_a,
    "truth"_a,
    "reference"_a,
    "(translation error mm, rotation error degrees) at a reference point (ComputeRigidPoseError).");
  m.def(
    "target_registration_error",
    [](const PyRigid & estimate, const PyRigid & truth, const std::vector<std::array<double, 3>> & points) {
      PointListType p;
      for (const auto & a : points)
        p.push_back(ToPoint(a));
      return ComputeTargetRegistrationError(estimate.T, truth.T, p);
    },
    "estimate"_a,
    "truth"_a,
    "points"_a,
    "RMS over the points of |estimate(p) - truth(p)| (ComputeTargetRegistrationError).");

  // ---------------------------------------------------------------- labels and truth
  py::class_<LabelInfo>(m, "LabelInfo")
    .def_readonly("label", &LabelInfo::Label)
    .def_readonly("number_of_voxels", &LabelInfo::NumberOfVoxels)
    .def_property_readonly("centroid", [](const LabelInfo & i) { return ToArray3(i.Centroid); })
    .def_property_readonly("corners", [](const LabelInfo & i) {
      std::vector<std::array<double, 3>> c;
      for (const auto & p : i.Corners)
        c.push_back(ToArray3(p));
      return c;
    });
  m.def(
    "label_info",
    [](const PyImage & labels) { return ComputeLabelInfo(As<LabelImageType>(labels, "labels")); },
    "labels"_a,
    "Every non-zero label with its voxel count, centroid and the 8 corners of its box (world mm).");
  m.def(
    "vertebra_name", [](int label) { return VertebraName(label); }, "label"_a);
  m.def(
    "_read_case_truth",
    [](const std::string & path) {
      const auto             t = ReadCaseTruth(path);
      std::map<int, PyRigid> v;
      for (const auto & kv : t.Vertebrae)
        v[kv.first] = NewRigid(kv.second);
      return py::make_tuple(t.Global ? py::cast(NewRigid(t.Global)) : py::none(), v, t.ScoredLabels, t.InfoJSON);
    },
    "path"_a);
}

void
BindViewGeometry(py::module_ & m)
{
  // ---------------------------------------------------------------- XRayViewGeometry
  using View = itk::XRayViewGeometry;
  py::class_<View>(m, "XRayViewGeometry", "One X-ray view: a point source and a flat detector (world mm, LPS).")
    .def(py::init([](const std::array<double, 3> & source,
                     const std::array<double, 3> & detectorOrigin,
                     const std::array<double, 3> & u,
                     const std::array<double, 3> & v,
                     const std::array<double, 2> & spacing,
                     const std::array<size_t, 2> & size,
                     const std::string &           intensity) {
           View::SpacingType s;
           s[0] = spacing[0];
           s[1] = spacing[1];
           View::SizeType z{ { size[0], size[1] } };
           if (intensity != "line-integral" && intensity != "raw")
             throw py::value_error("intensity must be \"line-integral\" or \"raw\"");
           try
           {
             return View(ToPoint(source),
                         ToPoint(detectorOrigin),
                         ToVector(u),
                         ToVector(v),
                         s,
                         z,
                         intensity == "raw" ? View::IntensityType::Raw : View::IntensityType::LineIntegral);
           }
           catch (const itk::ExceptionObject & e)
           {
             throw py::value_error(e.GetDescription());
           }
         }),
         "source"_a,
         "detector_origin"_a,
         "u"_a,
         "v"_a,
         "spacing"_a,
         "size"_a,
         "intensity"_a = "line-integral")
    .def_static(
      "from_carm",
      [](double                        angle,
         double                        cranioCaudal,
         double                        sad,
         double                        sid,
         const std::array<double, 3> & isocenter,
         const std::array<size_t, 2> & size,
         const std::array<double, 2> & spacing,
         const std::array<double, 2> & principalOffset) {
        View::CArmParameters c;
        c.GantryAngleDegrees = angle;
        c.CranioCaudalAngleDegrees = cranioCaudal;
        c.SourceToIsocenterDistance = sad;
        c.SourceToDetectorDistance = sid;
        c.Isocenter = ToPoint(isocenter);
        c.DetectorSize = View::SizeType{ { size[0], size[1] } };
        c.DetectorSpacing[0] = spacing[0];
        c.DetectorSpacing[1] = spacing[1];
        c.PrincipalPointOffset = principalOffset;
        try
        {
          return View::FromCArm(c);
        }
        catch (const itk::ExceptionObject & e)
        {
          throw py::value_error(e.GetDescription());
        }
      },
      "angle"_a = 0.0,
      "cranio_caudal"_a = 0.0,
      "sad"_a = 750.0,
      "sid"_a = 1200.0,
      "isocenter"_a = std::array<double, 3>{ { 0, 0, 0 } },
      "size"_a = std::array<size_t, 2>{ { 512, 512 } },
      "spacing"_a = std::array<double, 2>{ { 0.5, 0.5 } },
      "principal_offset"_a = std::array<double, 2>{ { 0, 0 } },
      "A C-arm view (as `spinereg geometry`): gantry angle about z (0 = AP, 90 = lateral), degrees, mm.")
    .def_static(
      "from_projection_matrix",
      [](const py::array_t<double> & P, const std::array<double, 2> & spacing, const std::array<size_t, 2> & size) {
        if (P.ndim() != 2 || P.shape(0) != 3 || P.shape(1) != 4)
          throw py::value_error("a projection matrix is 3x4");
        View::ProjectionMatrixType M;
        auto                       r = P.unchecked<2>();
        for (unsigned int i = 0; i < 3; ++i)
          for (unsigned int j = 0; j < 4; ++j)
            M(i, j) = r(i, j);
        View::SpacingType s;
        s[0] = spacing[0];
        s[1] = spacing[1];
        try
        {
          return View::FromProjectionMatrix(M, s, View::SizeType{ { size[0], size[1] } });
        }
        catch (const itk::ExceptionObject & e)
        {
          throw py::value_error(e.GetDescription());
        }
      },
      "matrix"_a,
      "spacing"_a,
      "size"_a)
    .def_static("read_json", &View::ReadJSON, "path"_a, "Reads a view.json (docs/formats.md).")
    .def_static(
      "from_json", [](const std::string & text) { return View::FromJSONString(text); }, "text"_a)
    .def("write_json", &View::WriteJSON, "path"_a)
    .def("to_json", &View::ToJSONString)
    .def_property_readonly("projection_matrix",
                           [](const View & v) {
                             const auto          P = v.GetProjectionMatrix();
                             py::array_t<double> out({ 3, 4 });
                             auto                w = out.mutable_unchecked<2>();
                             for (unsigned int i = 0; i < 3; ++i)
                               for (unsigned int j = 0; j < 4; ++j)
                                 w(i, j) = P(i, j);
                             return out;
                           })
    .def_property_readonly("source", [](const View & v) { return ToArray3(v.GetSource()); })
    .def_property_readonly("detector_origin", [](const View & v) { return ToArray3(v.GetDetectorOrigin()); })
    .def_property_readonly("u", [](const View & v) { return ToArray3(v.GetDetectorU()); })
    .def_property_readonly("v", [](const View & v) { return ToArray3(v.GetDetectorV()); })
    .def_property_readonly("normal", [](const View & v) { return ToArray3(v.GetDetectorNormal()); })
    .def_property_readonly("spacing",
                           [](const View & v) {
                             return std::array<double, 2>{ { v.GetSpacing()[0], v.GetSpacing()[1] } };
                           })
    .def_property_readonly("size",
                           [](const View & v) {
                             return std::array<size_t, 2>{ { v.GetSize()[0], v.GetSize()[1] } };
                           })
    .def_property_readonly(
      "intensity",
      [](const View & v) { return v.GetIntensity() == View::IntensityType::Raw ? "raw" : "line-integral"; })
    .def_property_readonly("source_to_detector_distance", &View::GetSourceToDetectorDistance)
    .def_property_readonly("principal_point", &View::GetPrincipalPoint)
    .def_property_readonly("detector_center", [](const View & v) { return ToArray3(v.GetDetectorCenter()); })
    .def(
      "detector_point",
      [](const View & v, double i, double j) { return ToArray3(v.GetDetectorPoint(i, j)); },
      "i"_a,
      "j"_a)
    .def(
      "project",
      [](const View & v, const std::array<double, 3> & x) -> py::object {
        double i = 0, j = 0;
        if (!v.Project(ToPoint(x), i, j))
          return py::none();
        return py::make_tuple(i, j);
      },
      "point"_a,
      "Continuous pixel (i, j) of a world point, or None behind the source.")
    .def("__repr__", [](const View & v) {
      std::ostringstream s;
      s << "<spinereg.XRayViewGeometry " << v.GetSize()[0] << "x" << v.GetSize()[1] << " source " << v.GetSource()
        << ">";
      return s.str();
    });
}

} // namespace spinereg_python
