/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkUltrasoundSimulationKernel.h"

#include "itkSpineRegNumerics.h"

#include <cmath>

namespace itk
{
namespace spinereg
{
UltrasoundProbeGeometry
UltrasoundProbeGeometry::MakeLinear(const Vector<double, 3> & beamDirection)
{
  UltrasoundProbeGeometry g;
  g.Type = ProbeType::Linear;
  g.BeamDirection = beamDirection;
  return g;
}

void
UltrasoundProbeGeometry::Validate() const
{
  auto checkDirection = [](const Vector<double, 3> & v, const char * what) {
    const double n = Norm3(v);
    if (!std::isfinite(n) || !(n > 1e-12))
    {
      itkGenericExceptionMacro(<< "ultrasound probe: the " << what << " has zero length or is not finite (" << v
                               << ")");
    }
  };
  if (Type == ProbeType::Linear)
  {
    checkDirection(BeamDirection, "beam direction");
    return;
  }
  checkDirection(Axis, "fan axis");
  checkDirection(LateralDirection, "fan lateral direction");
  const double c = std::abs(Axis * LateralDirection) / (Norm3(Axis) * Norm3(LateralDirection));
  if (c > 0.999)
  {
    itkGenericExceptionMacro(<< "ultrasound probe: the fan's lateral direction is parallel to its axis");
  }
  if (!(LateralHalfAngle > 0.0) || !(ElevationHalfAngle > 0.0) || !(LateralHalfAngle < 1.4) ||
      !(ElevationHalfAngle < 1.4))
  {
    itkGenericExceptionMacro(<< "ultrasound probe: fan half-angles must lie in (0, 1.4) rad; got " << LateralHalfAngle
                             << ", " << ElevationHalfAngle);
  }
  if (!(MaximumDepth > MinimumDepth) || !(MinimumDepth >= 0.0))
  {
    itkGenericExceptionMacro(<< "ultrasound probe: empty depth range [" << MinimumDepth << ", " << MaximumDepth << "]");
  }
  for (unsigned i = 0; i < 3; ++i)
  {
    if (!std::isfinite(Apex[i]))
    {
      itkGenericExceptionMacro(<< "ultrasound probe: the apex is not finite");
    }
  }
}

Vector<double, 3>
UltrasoundProbeGeometry::GetCentralBeamDirection() const
{
  Vector<double, 3> d = Type == ProbeType::Linear ? BeamDirection : Axis;
  d.Normalize();
  return d;
}

bool
UltrasoundProbeGeometry::IsInsideFieldOfView(const Point<double, 3> & x) const
{
  if (Type == ProbeType::Linear)
  {
    return true;
  }
  Vector<double, 3> ax = Axis / Norm3(Axis);
  Vector<double, 3> lat = LateralDirection - ax * (LateralDirection * ax);
  lat /= Norm3(lat);
  const Vector<double, 3> el = CrossProduct(ax, lat);
  const Vector<double, 3> v = x - Apex;
  const double            depth = Norm3(v);
  if (depth < MinimumDepth || depth > MaximumDepth)
  {
    return false;
  }
  const double along = v * ax;
  if (!(along > 0.0))
  {
    return false;
  }
  return std::abs(std::atan2(v * lat, along)) <= LateralHalfAngle &&
         std::abs(std::atan2(v * el, along)) <= ElevationHalfAngle;
}
} // namespace spinereg
} // namespace itk
