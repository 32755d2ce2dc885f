/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkRadiativeGaussianProjector_h
#define itkRadiativeGaussianProjector_h

#include "SpineRegRadiativeGaussiansExport.h"
#include "itkMultiThreaderBase.h"
#include "itkObject.h"
#include "itkObjectFactory.h"
#include "itkRadiativeGaussianSet.h"
#include "itkSpineRegTypes.h"
#include "itkXRayViewGeometry.h"

#include <Eigen/Core>

#include <array>
#include <vector>

namespace itk
{
/** \class RadiativeGaussianProjector
 * \brief Exact X-ray line integrals of a RadiativeGaussianSet, with analytic gradients.
 *
 * Renders, for each detector pixel of an XRayViewGeometry, the line integral
 * (in mm x 1/mm, unitless, the "line-integral" intensity of the CLI contract)
 * of the set's density along the ray from the source through the pixel
 * centre. Each Gaussian's integral is closed-form: along x(l) = s + l omega
 * (|omega| = 1),
 *   tau_i = rho_i sqrt(2 pi / a) exp(-E / 2),  a = omega^T M omega,
 * with E the squared Mahalanobis distance from the centre to the ray (see
 * radgs::GaussianLineIntegral). This is exact on the whole line, not the
 * affine "splatting" approximation; the truncation to the source-detector
 * segment is negligible for Gaussians more than CutoffSigma from both.
 *
 * Culling: each Gaussian's CutoffSigma ellipsoid projects onto the detector as
 * a conic (its outline); the conic's exact bounding box holds every pixel whose
 * ray passes within CutoffSigma (Mahalanobis) of the centre. The detector is
 * cut into TileSize x TileSize tiles and each tile keeps the list of
 * Gaussians whose box meets it. Rays farther than CutoffSigma
 * (Mahalanobis) from a centre skip that Gaussian. Tiles run in parallel
 * (MultiThreaderBase::ParallelizeArray); each pixel sums its Gaussians in set
 * order, so the image does not depend on the number of threads.
 *
 * Pose: the set may be placed in the world by a rigid transform (SetPose, an
 * Euler3DTransform mapping set coordinates to world coordinates, ZXY order);
 * then x_world = R (x_set - c) + c + t.
 *
 * Gradients: ComputeGradient() takes dLoss/dpixel and returns dLoss/d(every
 * Gaussian parameter: density, centre, quaternion, log-scales, the layout of
 * RadiativeGaussianSet) and dLoss/d(the pose's 6 Euler3D parameters: angleX,
 * angleY, angleZ in rad, tx, ty, tz in mm), all analytic.
 *
 * Throws on an empty or invalid set, an invalid view, and (in Render) when no
 * Gaussian projects onto the detector ("the view misses the Gaussians").
 * \ingroup SpineRegRadiativeGaussians
 */
class SpineRegRadiativeGaussians_EXPORT RadiativeGaussianProjector : public Object
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(RadiativeGaussianProjector);

  using Self = RadiativeGaussianProjector;
  using Superclass = Object;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;
  using ImageType = spinereg::ProjectionImageType;
  using PoseType = spinereg::RigidTransformType;
  using PoseGradientType = std::array<double, 6>;

  itkNewMacro(Self);
  itkTypeMacro(RadiativeGaussianProjector, Object);

  /** The Gaussians (in set coordinates; see SetPose). */
  void
  SetGaussians(const RadiativeGaussianSet & set);
  const RadiativeGaussianSet &
  GetGaussians() const
  {
    return m_Gaussians;
  }
  /** The view to render (validated on use). */
  void
  SetView(const XRayViewGeometry & view);
  const XRayViewGeometry &
  GetView() const
  {
    return m_View;
  }
  /** Set-to-world rigid pose; null (the default) is the identity. The
   * transform is copied (its parameters at the time of the call). */
  void
  SetPose(const PoseType * pose);
  /** The pose in use (identity when none was set). */
  const PoseType *
  GetPose() const
  {
    return m_Pose.GetPointer();
  }

  /** Cut-off in standard deviations; default 3.5. */
  itkSetClampMacro(CutoffSigma, double, 0.5, 20.0);
  itkGetConstMacro(CutoffSigma, double);
  /** Tile edge in pixels for culling; default 16. */
  itkSetClampMacro(TileSize, unsigned int, 1, 4096);
  itkGetConstMacro(TileSize, unsigned int);
  /** Work units for the multi-threader (default: ITK's global default). */
  itkSetClampMacro(NumberOfWorkUnits, unsigned int, 1, ITK_MAX_THREADS);
  itkGetConstMacro(NumberOfWorkUnits, unsigned int);

  /** Renders the view: an image of the view's size and spacing (origin 0,
   * identity direction, as XRayViewGeometry::AllocateImage()). */
  ImageType::Pointer
  Render();

  /** Gradients of a loss L with respect to the parameters, given
   * upstream = dL/dpixel (an image of the view's size).
   * \param upstream dL/dI on the detector.
   * \param setGradient receives 11 N numbers (layout of RadiativeGaussianSet, set coordinates).
   * \param poseGradient if not null, receives dL/d(pose parameters). */
  void
  ComputeGradient(const ImageType * upstream, std::vector<double> & setGradient, PoseGradientType * poseGradient);

  /** Gaussian-pixel pairs evaluated by the last Render() or ComputeGradient(). */
  itkGetConstMacro(NumberOfPairs, SizeValueType);
  /** Gaussians whose projected box meets the detector in the last call. */
  itkGetConstMacro(NumberOfVisibleGaussians, SizeValueType);

protected:
  RadiativeGaussianProjector();
  ~RadiativeGaussianProjector() override = default;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  struct Prepared
  {
    double P[3];
    double M[9];
    double Rho;
    int    I0, I1, J0, J1; // inclusive pixel box; I0 > I1 when off the detector
  };
  /** Prepares the per-Gaussian data (m_Prepared, m_RayData) and, after a
   * SetView(), the ray table; does nothing when nothing changed since the last call. */
  void
  Prepare();
  /** Per-pixel unit ray direction and its products (9 numbers per pixel). */
  static constexpr size_t RayStride = 9;
  std::vector<double>
  ComputeRayTable() const;
  /** Per-Gaussian data shared by every ray (all rays start at the source). */
  struct GaussianRayData
  {
    double M6[6];     // M00 M11 M22 M01 M02 M12
    double MDelta[3]; // M (s - p)
    double Delta[3];  // s - p
    double C;         // (s-p)^T M (s-p)
  };
  std::vector<GaussianRayData>
  ComputeGaussianRayData(const Eigen::Vector3d & source) const;

  RadiativeGaussianSet         m_Gaussians;
  XRayViewGeometry             m_View;
  PoseType::Pointer            m_Pose;
  double                       m_CutoffSigma{ 3.5 };
  unsigned int                 m_TileSize{ 16 };
  unsigned int                 m_NumberOfWorkUnits{ 0 };
  std::vector<Prepared>        m_Prepared;
  std::vector<GaussianRayData> m_RayData;
  std::vector<double>          m_Rays; // ray table of m_View (empty after SetView)
  ModifiedTimeType             m_PreparedTime{ 0 };
  SizeValueType                m_NumberOfPairs{ 0 };
  SizeValueType                m_NumberOfVisibleGaussians{ 0 };
  MultiThreaderBase::Pointer   m_MultiThreader;
};
} // namespace itk

#endif
