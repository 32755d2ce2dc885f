/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegRigidPose_h
#define itkSpineRegRigidPose_h

#include "SpineRegCoreExport.h"
#include "itkSpineRegTypes.h"
#include "itkTransform.h"

#include <array>
#include <string>
#include <vector>

namespace itk
{
namespace spinereg
{
/** Rigid pose helpers. A pose maps intraoperative world points to CT points
 * (p_ct = T(p_world)), as every SpineReg registration result does. */

/** Euler3D transform about `center` with angles (radians, ZXY order as ITK's
 * Euler3DTransform computes them) and translation (mm). */
SpineRegCore_EXPORT RigidTransformType::Pointer
                    MakeRigidTransform(const RigidTransformType::InputPointType & center,
                                       double                                     angleX,
                                       double                                     angleY,
                                       double                                     angleZ,
                                       double                                     tx,
                                       double                                     ty,
                                       double                                     tz);

/** Reads a rigid transform from any ITK transform file (Euler3D,
 * VersorRigid3D, QuaternionRigid, a rigid Affine/MatrixOffset, or a composite
 * whose components are rigid) and returns it as an Euler3D transform; throws
 * if the file is unreadable or the transform is not rigid (orthonormal matrix
 * with determinant +1 within 1e-6). */
SpineRegCore_EXPORT RigidTransformType::Pointer
                    ReadRigidTransform(const std::string & fileName);

/** Converts any rigid 3D transform (as above) to Euler3D, keeping `center`
 * as the centre of rotation. */
SpineRegCore_EXPORT RigidTransformType::Pointer
ToRigidTransform(const Transform<double, 3, 3> * transform, const RigidTransformType::InputPointType & center);

/** a o b (apply b first), as an Euler3D transform with b's centre. */
SpineRegCore_EXPORT RigidTransformType::Pointer
                    ComposeRigid(const RigidTransformType * a, const RigidTransformType * b);

/** The inverse as Euler3D. */
SpineRegCore_EXPORT RigidTransformType::Pointer
                    InvertRigid(const RigidTransformType * t);

/** Differences between an estimated and a true pose at a reference point:
 * translation error (mm) = |e(c) - t(c)|, rotation error (degrees) = angle of
 * R_e R_t^T. */
struct RigidPoseError
{
  double TranslationMM{ 0.0 };
  double RotationDegrees{ 0.0 };
};
SpineRegCore_EXPORT RigidPoseError
ComputeRigidPoseError(const RigidTransformType *                 estimate,
                      const RigidTransformType *                 truth,
                      const RigidTransformType::InputPointType & reference);

using PointListType = std::vector<Point<double, 3>>;

/** Target registration error: RMS over the points of |estimate(p) - truth(p)|
 * (with the 8 bounding-box corners of a vertebra as points, this is the
 * protocol's TRE). Throws on an empty point list. */
SpineRegCore_EXPORT double
ComputeTargetRegistrationError(const Transform<double, 3, 3> * estimate,
                               const Transform<double, 3, 3> * truth,
                               const PointListType &           points);

/** The 8 corners of an axis-aligned (in index space) box given by its two
 * physical extreme corners' indices, mapped through the image geometry. */
SpineRegCore_EXPORT PointListType
BoxCorners(const Point<double, 3> & lower, const Point<double, 3> & upper);

} // namespace spinereg
} // namespace itk

#endif
