/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg._spinereg: the pybind11 extension behind the `spinereg` Python
// package (Wrapping/Python/spinereg/__init__.py adds the keyword-argument
// layer). The bindings are split by library part (spineregPython*.cxx);
// docs/python.md is the reference.
#include "spineregPythonCommon.h"

using namespace spinereg_python;

PYBIND11_MODULE(_spinereg, m)
{
  m.doc() = "SpineReg: spine CT to X-ray / ultrasound registration (ITK), the compiled core of `spinereg`.";

  // The library's errors: an itk::ExceptionObject becomes a RuntimeError
  // holding its description (the one line the CLI prints).
  py::register_exception_translator([](std::exception_ptr p) {
    try
    {
      if (p)
      {
        std::rethrow_exception(p);
      }
    }
    catch (const itk::ExceptionObject & e)
    {
      PyErr_SetString(PyExc_RuntimeError, e.GetDescription());
    }
  });

  BindImages(m);
  BindTransformsAndLabels(m);
  BindViewGeometry(m);
  BindDRR(m);
  BindPhantom(m);
  BindXRayRegistration(m);
  BindUltrasoundRegistration(m);
  BindGaussianRegistration(m);
}
