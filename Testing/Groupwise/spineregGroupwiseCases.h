/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef spineregGroupwiseCases_h
#define spineregGroupwiseCases_h

// Phantom cases for the groupwise evaluation, made with the Phantom module's
// public API only: the CT (and labels) of the natural spine, and an ultrasound
// acquired from an anatomy whose vertebrae moved (truth.Vertebrae: the
// options' per-vertebra perturbation and curvature change, as `spinereg
// phantom --perturb-mm --perturb-deg --curve-change` writes them).

#include "itkSpineRegPhantomCase.h"
#include "itkUltrasoundAcquisitionSimulator.h"

#include <string>

namespace spinereg
{
/** Writes a phantom case (WritePhantomCase) and its ultrasound (WriteUltrasoundCase). */
inline void
WriteGroupwisePhantomCase(const std::string & dir, const itk::spinereg::PhantomCaseOptions & o)
{
  using namespace itk::spinereg;
  WritePhantomCase(dir, o);
  UltrasoundCaseOptions us;
  us.NumberOfWorkUnits = o.NumberOfWorkUnits;
  WriteUltrasoundCase(dir, o, us);
}
} // namespace spinereg

#endif
