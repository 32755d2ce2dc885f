/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkXRayViewGeometry_h
#define itkXRayViewGeometry_h

#include "SpineRegCoreExport.h"
#include "itkImage.h"
#include "itkPoint.h"
#include "itkVector.h"
#include "itkSize.h"
#include "vnl/vnl_matrix_fixed.h"

#include <array>
#include <iosfwd>
#include <string>

namespace itk
{
/** \class XRayViewGeometry
 * \brief Geometry of one X-ray view: a point source and a flat detector.
 *
 * The detector pixel (i, j) (i along columns, j along rows, zero-based, pixel
 * centres) lies at `origin + i * spacing[0] * u + j * spacing[1] * v` in world
 * space (ITK physical space, LPS, millimetres). The X-ray image that goes with
 * a view is an `itk::Image<float, 2>` of the view's size and spacing; its 2D
 * origin and direction are not used (the 3D placement lives here).
 *
 * The ray through pixel (i, j) is `r(lambda) = source + lambda (d(i,j) - source)`,
 * lambda in [0, 1] from the source to the detector. A world point x projects to
 * continuous pixel coordinates (i, j) and to its own `lambda = |x - s| / |d - s|`
 * (so 1/lambda is the magnification at x).
 *
 * Equivalent forms: a 3x4 projection matrix `P = B^-1 [I | -s]` with
 * `B = [spacing[0] u | spacing[1] v | origin - source]`, which maps homogeneous
 * world points to homogeneous pixel coordinates (i, j, 1) with a positive last
 * coordinate for points in front of the source; and the JSON file of the
 * `spinereg` command line (docs/formats.md), see ReadJSON() and WriteJSON().
 *
 * This is a value class (copyable, cheap). Every constructor and builder
 * validates the geometry and throws an itk::ExceptionObject that says what is
 * wrong: a non-finite number, u or v not of unit length, u and v parallel, a
 * zero or negative spacing, a zero size, or a source on the detector plane.
 *
 * \ingroup SpineRegCore
 */
class SpineRegCore_EXPORT XRayViewGeometry
{
public:
  using PointType = Point<double, 3>;
  using VectorType = Vector<double, 3>;
  using SpacingType = Vector<double, 2>;
  using SizeType = Size<2>;
  using ProjectionMatrixType = vnl_matrix_fixed<double, 3, 4>;
  using Matrix3Type = vnl_matrix_fixed<double, 3, 3>;
  using ImageType = Image<float, 2>;

  /** What the X-ray image holds: -log(I/I0) (line integrals), or raw I. */
  enum class IntensityType
  {
    LineIntegral,
    Raw
  };

  /** C-arm parameters for FromCArm(). The gantry rotates about the world z
   * axis (patient superior) through the isocentre. At angle 0 the view is
   * anterior-posterior: the source is anterior (-y in LPS) and the detector
   * posterior; at +90 degrees the source is on the patient's left (+x) and the
   * detector on the right (a lateral view). The detector u axis lies in the
   * axial plane ((1,0,0) at angle 0, patient's left to the image's right), v
   * points inferior (-z), so an image row 0 is cranial. The cranio-caudal
   * angle then tilts the whole C-arm about its own u axis. */
  struct CArmParameters
  {
    double      SourceToIsocenterDistance{ 750.0 };
    double      SourceToDetectorDistance{ 1200.0 };
    double      GantryAngleDegrees{ 0.0 };
    double      CranioCaudalAngleDegrees{ 0.0 };
    PointType   Isocenter{ 0.0 };
    SizeType    DetectorSize{ { 512, 512 } };
    SpacingType DetectorSpacing{ 0.5 };
    /** Offset of the principal point from the detector centre, in mm along u and v. */
    std::array<double, 2> PrincipalPointOffset{ { 0.0, 0.0 } };
  };

  /** An unset view (size 0); IsValid() is false until one is assigned. */
  XRayViewGeometry() = default;

  /** The general constructor; validates and throws on a bad geometry. */
  XRayViewGeometry(const PointType &   source,
                   const PointType &   detectorOrigin,
                   const VectorType &  u,
                   const VectorType &  v,
                   const SpacingType & spacing,
                   const SizeType &    size,
                   IntensityType       intensity = IntensityType::LineIntegral);

  static XRayViewGeometry
  FromCArm(const CArmParameters & parameters);

  /** Recover source, detector placement and axes from a 3x4 projection matrix
   * (pixel coordinates as above, the matrix scaled so that points in front of
   * the source have a positive last coordinate; any positive scale is
   * accepted). The spacing fixes the scale of the detector: the first column
   * of B must come out as spacing[0] * u, and its second column's length must
   * agree with spacing[1] within 0.1 %, else the matrix does not describe a
   * detector with this spacing and an exception is thrown. */
  static XRayViewGeometry
  FromProjectionMatrix(const ProjectionMatrixType & P, const SpacingType & spacing, const SizeType & size);

  /** The same from intrinsics K (3x3, pixels) and extrinsics [R | t]
   * (world to camera): P = K [R | t]. */
  static XRayViewGeometry
  FromIntrinsics(const Matrix3Type &       K,
                 const Matrix3Type &       R,
                 const Vector<double, 3> & t,
                 const SpacingType &       spacing,
                 const SizeType &          size);

  /** Reads the view.json format of docs/formats.md; throws with the file name
   * and the problem on a missing file, bad JSON, a missing key or a bad geometry. */
  static XRayViewGeometry
  ReadJSON(const std::string & fileName);
  static XRayViewGeometry
  FromJSONString(const std::string & text, const std::string & where = "JSON string");
  /** Writes view.json atomically (a temporary file renamed into place). */
  void
  WriteJSON(const std::string & fileName) const;
  std::string
  ToJSONString() const;

  /** Throws an itk::ExceptionObject describing the first problem found. */
  void
  Validate() const;
  bool
  IsValid() const noexcept;

  const PointType &
  GetSource() const
  {
    return m_Source;
  }
  const PointType &
  GetDetectorOrigin() const
  {
    return m_DetectorOrigin;
  }
  const VectorType &
  GetDetectorU() const
  {
    return m_U;
  }
  const VectorType &
  GetDetectorV() const
  {
    return m_V;
  }
  const SpacingType &
  GetSpacing() const
  {
    return m_Spacing;
  }
  const SizeType &
  GetSize() const
  {
    return m_Size;
  }
  IntensityType
  GetIntensity() const
  {
    return m_Intensity;
  }
  void
  SetIntensity(IntensityType intensity)
  {
    m_Intensity = intensity;
  }

  /** Unit normal of the detector plane, pointing away from the source. */
  VectorType
  GetDetectorNormal() const;
  /** Perpendicular distance from the source to the detector plane (mm). */
  double
  GetSourceToDetectorDistance() const;
  /** Continuous pixel coordinates of the foot of the perpendicular from the source. */
  std::array<double, 2>
  GetPrincipalPoint() const;
  /** World position of the detector centre (pixel ((n-1)/2, (m-1)/2)). */
  PointType
  GetDetectorCenter() const;

  /** World position of detector pixel (i, j) (continuous, pixel centres). */
  PointType
  GetDetectorPoint(double i, double j) const;

  /** Ray through pixel (i, j): start = source, direction = d(i,j) - source
   * (not normalised: lambda = 1 is the detector). */
  void
  GetRay(double i, double j, PointType & start, VectorType & direction) const;

  /** Project a world point. Returns false (and leaves i, j untouched) when the
   * point is on or behind the plane through the source parallel to the
   * detector. lambda, if given, receives the point's fraction of the way from
   * the source to the detector along its ray. */
  bool
  Project(const PointType & x, double & i, double & j, double * lambda = nullptr) const;

  /** True if continuous pixel (i, j) is on the detector (within half a pixel
   * of the outer pixel centres). */
  bool
  IsInside(double i, double j) const;

  ProjectionMatrixType
  GetProjectionMatrix() const;

  /** The view after moving the whole C-arm rigidly: every point p becomes
   * R p + t (for example to express a view in another world frame). */
  XRayViewGeometry
  Transformed(const Matrix3Type & R, const Vector<double, 3> & t) const;

  /** A new image of the view's size and spacing (origin 0, identity direction),
   * filled with zeros. */
  ImageType::Pointer
  AllocateImage() const;

  /** Throws unless the image has this view's size (and spacing, within 1e-6
   * relative), with a message naming `what`. */
  void
  CheckImageMatches(const ImageBase<2> * image, const std::string & what) const;

  void
  Print(std::ostream & os, Indent indent = Indent()) const;

private:
  void
  UpdateDerived();

  PointType     m_Source{ 0.0 };
  PointType     m_DetectorOrigin{ 0.0 };
  VectorType    m_U{ 0.0 };
  VectorType    m_V{ 0.0 };
  SpacingType   m_Spacing{ 0.0 };
  SizeType      m_Size{ { 0, 0 } };
  IntensityType m_Intensity{ IntensityType::LineIntegral };

  // Derived: B^-1 (3x3) so that [i, j, 1] ~ Binv (x - s).
  Matrix3Type m_BInverse;
  VectorType  m_Normal{ 0.0 };
};

SpineRegCore_EXPORT std::ostream &
                    operator<<(std::ostream & os, const XRayViewGeometry & view);

} // namespace itk

#endif
