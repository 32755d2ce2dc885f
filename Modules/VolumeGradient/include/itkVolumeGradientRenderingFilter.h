/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkVolumeGradientRenderingFilter_h
#define itkVolumeGradientRenderingFilter_h

#include "SpineRegVolumeGradientExport.h"
#include "itkGradientVolume.h"
#include "itkImageSource.h"
#include "itkMatrixOffsetTransformBase.h"
#include "itkXRayViewGeometry.h"

#include <mutex>

namespace itk
{
namespace spinereg
{
/** Linear world-to-CT transform (Euler3D, VersorRigid3D, Affine...). */
using LinearTransformType = MatrixOffsetTransformBase<double, 3, 3>;

namespace detail
{
/** Volume gradient rendering of one view into two row-major buffers of
 * view.GetSize() pixels: du = dI/di and dv = dI/dj (per pixel, line
 * integrals as a DRR in mm x 1/mm):
 * `dI/di = integral of lambda grad(mu)(r) . (spacing[0] u) ds` over the ray's
 * arc length s, sampled at lambda = k * step / |d - s| (a grid anchored at the
 * source, so every ray uses the same samples with or without skipping),
 * trilinear interpolation of the gradient, in CT space through the
 * world-to-CT transform. With useOctree, samples in empty octree cells are
 * skipped (same result, fewer samples). workUnits <= 1 runs on the calling
 * thread. With `pixels`, only i in [pixels[0], pixels[1]) and j in
 * [pixels[2], pixels[3]) are rendered (the buffers are still whole images).
 * Returns the number of gradient samples taken. */
SpineRegVolumeGradient_EXPORT SizeValueType
RenderGradientImages(const GradientVolume &      volume,
                     const XRayViewGeometry &    view,
                     const LinearTransformType * worldToCT,
                     double                      stepMM,
                     bool                        useOctree,
                     float *                     du,
                     float *                     dv,
                     unsigned int                workUnits,
                     const unsigned int *        pixels = nullptr);
/** Ray-cast DRR (trilinear, fixed step on the same lambda grid) of an
 * attenuation volume (1/mm) into one row-major buffer; pixel = line integral. */
SpineRegVolumeGradient_EXPORT void
RenderAttenuationDRR(const Image<float, 3> *     mu,
                     const XRayViewGeometry &    view,
                     const LinearTransformType * worldToCT,
                     double                      stepMM,
                     float *                     drr,
                     unsigned int                workUnits);

/** 3x3 Sobel derivatives of a row-major image (edges replicated), scaled to
 * a per-pixel derivative (divided by 8): gx along i (columns), gy along j. */
SpineRegVolumeGradient_EXPORT void
SobelGradient2D(const float * image, unsigned int nx, unsigned int ny, float * gx, float * gy);

/** Separable Gaussian smoothing in place (sigma in pixels; <= 0 does nothing). */
SpineRegVolumeGradient_EXPORT void
GaussianSmooth2D(float * image, unsigned int nx, unsigned int ny, double sigma);

/** A view whose pixels are blocks of factor x factor original pixels (the
 * detector size rounded down), and the matching block average of an image. */
SpineRegVolumeGradient_EXPORT XRayViewGeometry
                              ShrinkView(const XRayViewGeometry & view, unsigned int factor);
SpineRegVolumeGradient_EXPORT Image<float, 2>::Pointer
                              ShrinkImage(const Image<float, 2> * image, unsigned int factor);
} // namespace detail
} // namespace spinereg

/** \class VolumeGradientRenderingFilter
 * \brief Volume Gradient Rendering (VGR): the two DRR-gradient images of a
 * view, computed directly from the CT's gradient volume (Wein et al. 2005,
 * eq. 7-8), with empty-space skipping through the gradient octree.
 *
 * Output 0 is dI/di (along the detector's u axis, per pixel), output 1 is
 * dI/dj (along v). Both are images of the view's size and spacing (origin 0,
 * identity direction, as XRayViewGeometry::AllocateImage()). They equal the
 * finite-difference gradients of the DRR of the (thresholded) attenuation up
 * to the Sobel smoothing of the gradient volume and the ray-length term
 * (d|d-s|/di) I / |d-s|, which is below 1e-3 of I per pixel for clinical
 * geometries.
 *
 * \ingroup SpineRegVolumeGradient
 */
class SpineRegVolumeGradient_EXPORT VolumeGradientRenderingFilter : public ImageSource<Image<float, 2>>
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(VolumeGradientRenderingFilter);

  using Self = VolumeGradientRenderingFilter;
  using Superclass = ImageSource<Image<float, 2>>;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;
  itkNewMacro(Self);
  itkTypeMacro(VolumeGradientRenderingFilter, ImageSource);

  using OutputImageType = Image<float, 2>;
  using TransformType = spinereg::LinearTransformType;

  /** The gradient volume (GradientVolumeFilter's output 1, a required
   * pipeline input: the filter runs when it is out of date); must hold the
   * dense image. */
  itkSetInputMacro(GradientVolume, GradientVolume);
  itkGetInputMacro(GradientVolume, GradientVolume);
  /** World-to-CT transform; null means identity. */
  itkSetConstObjectMacro(Transform, TransformType);
  itkGetConstObjectMacro(Transform, TransformType);
  /** Sampling step along each ray in mm (> 0). */
  itkSetMacro(StepLength, double);
  itkGetConstMacro(StepLength, double);
  /** Skip empty octree cells (the result is the same). */
  itkSetMacro(UseOctree, bool);
  itkGetConstMacro(UseOctree, bool);
  itkBooleanMacro(UseOctree);

  /** The view to render. */
  void
  SetView(const XRayViewGeometry & view)
  {
    m_View = view;
    this->Modified();
  }
  const XRayViewGeometry &
  GetView() const
  {
    return m_View;
  }

  /** dI/di image (output 0) and dI/dj image (output 1). */
  OutputImageType *
  GetGradientU()
  {
    return this->GetOutput(0);
  }
  OutputImageType *
  GetGradientV()
  {
    return this->GetOutput(1);
  }
  /** Gradient samples taken by the last Update(). */
  itkGetConstMacro(NumberOfSamples, SizeValueType);

protected:
  VolumeGradientRenderingFilter();
  ~VolumeGradientRenderingFilter() override = default;

  void
  GenerateOutputInformation() override;
  void
  EnlargeOutputRequestedRegion(DataObject * output) override;
  void
  BeforeThreadedGenerateData() override;
  /** The rays of the region's pixels, in both outputs. */
  void
  DynamicThreadedGenerateData(const OutputImageRegionType & outputRegionForThread) override;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  TransformType::ConstPointer m_Transform;
  XRayViewGeometry            m_View;
  double                      m_StepLength{ 1.0 };
  bool                        m_UseOctree{ true };
  SizeValueType               m_NumberOfSamples{ 0 };
  std::mutex                  m_SamplesMutex;
};

} // namespace itk

#endif
