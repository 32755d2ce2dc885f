/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkRadiativeGaussianSource_h
#define itkRadiativeGaussianSource_h

#include "SpineRegRadiativeGaussiansExport.h"
#include "itkImageSource.h"
#include "itkRadiativeGaussianSet.h"

#include <atomic>
#include <vector>

namespace itk
{
/** \class RadiativeGaussianSource
 * \brief Voxelizes the density of a RadiativeGaussianSet on any ITK grid.
 *
 * The output pixel at index k holds rho(x_k) = sum_i rho_i exp(-1/2 (x_k -
 * p_i)^T Sigma_i^-1 (x_k - p_i)) at the voxel centre x_k = origin + direction
 * diag(spacing) k (the image's full geometry, direction included). Each
 * Gaussian only touches the voxels within CutoffSigma standard deviations
 * (Mahalanobis distance) of its centre: its k-sigma ellipsoid's bounding box
 * is mapped to index space and intersected with each thread's region.
 * Multi-threaded over output regions; each voxel sums its Gaussians in set
 * order, so the result does not depend on the number of threads.
 *
 * ComputeGradient() is the adjoint: given dLoss/dvoxel on the same grid it
 * returns dLoss/dparameters (11 per Gaussian), used by the prior fit and the
 * total-variation term of the reconstruction.
 *
 * The grid is set with SetSize/SetOrigin/SetSpacing/SetDirection or copied
 * from a reference image with SetReferenceImage().
 * \ingroup SpineRegRadiativeGaussians
 */
class SpineRegRadiativeGaussians_EXPORT RadiativeGaussianSource : public ImageSource<Image<float, 3>>
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(RadiativeGaussianSource);

  using Self = RadiativeGaussianSource;
  using Superclass = ImageSource<Image<float, 3>>;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;
  using OutputImageType = Image<float, 3>;
  using RegionType = OutputImageType::RegionType;
  using SizeType = OutputImageType::SizeType;
  using SpacingType = OutputImageType::SpacingType;
  using PointType = OutputImageType::PointType;
  using DirectionType = OutputImageType::DirectionType;

  itkNewMacro(Self);
  itkTypeMacro(RadiativeGaussianSource, ImageSource);

  /** The Gaussians to voxelize (validated at update time). */
  void
  SetGaussians(const RadiativeGaussianSet & set);
  const RadiativeGaussianSet &
  GetGaussians() const
  {
    return m_Gaussians;
  }

  /** Output grid: number of voxels along each index axis. */
  itkSetMacro(Size, SizeType);
  itkGetConstReferenceMacro(Size, SizeType);
  /** Output grid: voxel spacing (mm, > 0). */
  itkSetMacro(Spacing, SpacingType);
  itkGetConstReferenceMacro(Spacing, SpacingType);
  /** Output grid: physical position of voxel index 0. */
  itkSetMacro(Origin, PointType);
  itkGetConstReferenceMacro(Origin, PointType);
  /** Output grid: direction cosines (columns = index axes in world space; invertible). */
  itkSetMacro(Direction, DirectionType);
  itkGetConstReferenceMacro(Direction, DirectionType);
  /** Copies size (of the largest region, whose index must be 0), origin,
   * spacing and direction from an image. */
  void
  SetReferenceImage(const ImageBase<3> * image);

  /** Cut-off in standard deviations (Mahalanobis distance); default 3.5. */
  itkSetClampMacro(CutoffSigma, double, 0.5, 20.0);
  itkGetConstMacro(CutoffSigma, double);

  /** dLoss/dparameters (11 per Gaussian, the layout of RadiativeGaussianSet)
   * of a loss whose gradient with respect to the output voxels is `upstream`
   * (same grid as the output; the same cut-off is applied). Multi-threaded
   * over Gaussians, deterministic. Call after Update() or on its own (the grid
   * and the set must be set).
   * \param upstream dLoss/dvoxel image.
   * \param gradient receives 11 N numbers. */
  void
  ComputeGradient(const OutputImageType * upstream, std::vector<double> & gradient);

  /** Voxel-Gaussian pairs evaluated by the last Update() (for benchmarks). */
  itkGetConstMacro(NumberOfEvaluations, SizeValueType);

protected:
  RadiativeGaussianSource();
  ~RadiativeGaussianSource() override = default;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;
  void
  GenerateOutputInformation() override;
  void
  EnlargeOutputRequestedRegion(DataObject * output) override;
  void
  BeforeThreadedGenerateData() override;
  void
  DynamicThreadedGenerateData(const RegionType & outputRegionForThread) override;
  void
  AfterThreadedGenerateData() override;

private:
  /** Per-Gaussian data in world space, cached for the threads. */
  struct Prepared
  {
    double   Rho;
    double   P[3];
    double   M[9];
    Index<3> Lower;
    Index<3> Upper; // inclusive; Lower > Upper means no voxel
  };
  void
  Prepare();

  RadiativeGaussianSet       m_Gaussians;
  SizeType                   m_Size;
  SpacingType                m_Spacing;
  PointType                  m_Origin;
  DirectionType              m_Direction;
  double                     m_CutoffSigma{ 3.5 };
  std::vector<Prepared>      m_Prepared;
  SizeValueType              m_NumberOfEvaluations{ 0 };
  std::atomic<SizeValueType> m_EvaluationCounter{ 0 };
};
} // namespace itk

#endif
