/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkDRRImageFilterEnums_h
#define itkDRRImageFilterEnums_h

#include "SpineRegProjectionExport.h"

#include <cstdint>
#include <iosfwd>

namespace itk
{
/** \class DRRImageFilterEnums
 * \brief Enumerations of DRRImageFilter.
 * \ingroup SpineRegProjection
 */
class SpineRegProjection_EXPORT DRRImageFilterEnums
{
public:
  /** How the line integral is computed along each ray.
   * - Siddon: exact radiological path through the voxels, each voxel a box of
   *   constant mu (boundaries at index +-0.5);
   * - Trilinear: midpoint-rule sampling of the trilinearly interpolated mu
   *   with a fixed step (StepLength, mm). */
  enum class Method : uint8_t
  {
    Siddon,
    Trilinear
  };
};
SpineRegProjection_EXPORT std::ostream &
                          operator<<(std::ostream & out, const DRRImageFilterEnums::Method value);

} // namespace itk

#endif
