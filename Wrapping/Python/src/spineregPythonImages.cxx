/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Python bindings: Image, NumPy conversion and image files.
#include "spineregPythonCommon.h"

namespace spinereg_python
{
void
BindImages(py::module_ & m)
{
  // ---------------------------------------------------------------- Image
  py::class_<PyImage>(m, "Image", "An ITK image (float32 or uint8, 2D or 3D) with its physical geometry.")
    .def_static("_from_numpy",
                &FromNumPy,
                "array"_a,
                "pixel_type"_a,
                "spacing"_a = py::none(),
                "origin"_a = py::none(),
                "direction"_a = py::none())
    .def(
      "to_numpy",
      [](py::object self) {
        const auto & im = self.cast<const PyImage &>();
        return im.Visit([&](auto * i) { return ToNumPy(i, true, self); });
      },
      "A copy of the pixels as a NumPy array, axes [z, y, x] (2D: [y, x]).")
    .def_property_readonly(
      "array",
      [](py::object self) {
        const auto & im = self.cast<const PyImage &>();
        return im.Visit([&](auto * i) { return ToNumPy(i, false, self); });
      },
      "The pixels as a writable NumPy view (no copy; keeps the image alive), axes [z, y, x].")
    .def_property_readonly("dimension", [](const PyImage & im) { return im.Dimension; })
    .def_property_readonly("pixel_type", [](const PyImage & im) { return im.Pixel; })
    .def_property_readonly("size",
                           [](const PyImage & im) {
                             return im.Visit([](auto * i) {
                               std::vector<size_t> s;
                               for (auto v : i->GetBufferedRegion().GetSize())
                                 s.push_back(v);
                               return s;
                             });
                           })
    .def_property(
      "spacing",
      [](const PyImage & im) {
        return im.Visit([](auto * i) { return std::vector<double>(i->GetSpacing().Begin(), i->GetSpacing().End()); });
      },
      [](PyImage & im, const std::vector<double> & s) {
        im.Visit([&](auto * i) {
          SetGeometry<std::decay_t<decltype(*i)>::ImageDimension>(i, s, std::nullopt, std::nullopt);
          return 0;
        });
      })
    .def_property(
      "origin",
      [](const PyImage & im) {
        return im.Visit([](auto * i) { return std::vector<double>(i->GetOrigin().Begin(), i->GetOrigin().End()); });
      },
      [](PyImage & im, const std::vector<double> & o) {
        im.Visit([&](auto * i) {
          SetGeometry<std::decay_t<decltype(*i)>::ImageDimension>(i, std::nullopt, o, std::nullopt);
          return 0;
        });
      })
    .def_property(
      "direction",
      [](const PyImage & im) {
        return im.Visit([](auto * i) {
          constexpr unsigned int D = std::decay_t<decltype(*i)>::ImageDimension;
          py::array_t<double>    out({ D, D });
          auto                   w = out.mutable_unchecked<2>();
          for (unsigned int r = 0; r < D; ++r)
            for (unsigned int c = 0; c < D; ++c)
              w(r, c) = i->GetDirection()[r][c];
          return out;
        });
      },
      [](PyImage & im, const py::array_t<double> & d) {
        im.Visit([&](auto * i) {
          SetGeometry<std::decay_t<decltype(*i)>::ImageDimension>(i, std::nullopt, std::nullopt, d);
          return 0;
        });
      })
    .def("__repr__", [](const PyImage & im) {
      return im.Visit([&](auto * i) {
        std::string s = "<spinereg.Image " + im.Describe() + " size (";
        const auto  z = i->GetBufferedRegion().GetSize();
        for (unsigned int k = 0; k < z.GetSizeDimension(); ++k)
          s += (k ? ", " : "") + std::to_string(z[k]);
        return s + ")>";
      });
    });

  m.def("_read_image", &ReadAnyImage, "path"_a, "pixel_type"_a = "", "dimension"_a = 0, "what"_a = "image");
  m.def(
    "write_image",
    [](const PyImage & image, const std::string & path) {
      image.Visit([&](auto * i) {
        py::gil_scoped_release nogil;
        WriteImageAtomic(i, path);
        return 0;
      });
    },
    "image"_a,
    "path"_a,
    "Writes an image atomically (temporary file, then rename; compressed) in the format of the extension.");
}

} // namespace spinereg_python
