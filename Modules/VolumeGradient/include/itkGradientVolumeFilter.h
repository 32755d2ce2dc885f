/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkGradientVolumeFilter_h
#define itkGradientVolumeFilter_h

#include "SpineRegVolumeGradientExport.h"
#include "itkGradientVolume.h"
#include "itkImageToImageFilter.h"
#include "itkSpineRegTypes.h"

namespace itk
{
/** \class GradientVolumeFilter
 * \brief Gradient volume of a CT for volume-gradient 2D/3D registration.
 *
 * Steps (Wein et al. 2005):
 *  1. window crop of the HU values to [WindowMinimum, WindowMaximum];
 *  2. attenuation `mu = MuWater * (1 + HU / 1000)`, clamped at 0, of the
 *     cropped HU; with AttenuationRelativeToWindow (the default) the value at
 *     the window's lower end is subtracted, so everything below the window is
 *     mu = 0 (for the default window starting at -1000 HU this is the same);
 *     a bone window then gives a bone-only DRR for VRT, without the
 *     silhouette of the CT's box or of the soft tissue;
 *  3. 3D Sobel gradient (27 taps: central difference along the axis, [1 2 1]
 *     smoothing across), divided by the spacing and rotated by the direction
 *     matrix into a physical-space gradient (1/mm^2); edges replicate;
 *  4. selection of the significant voxels by gradient magnitude: an absolute
 *     threshold, a fraction of the maximum magnitude, or a target fraction of
 *     the eligible voxels (a 65536-bin histogram quantile);
 *  5. optional restriction to a mask (a label map, one label or any non-zero),
 *     dilated by MaskDilationRadius voxels so the bone's outer edge is kept.
 *
 * Output 0 is the dense gradient with non-significant voxels set to zero.
 * Output 1 (GetGradientVolume()) is the bundle with the compact voxel list
 * (memory proportional to the selection), the empty-block cells (with the
 * gradient bricks if BuildBricks) and (if KeepAttenuationImage) the windowed
 * attenuation image; connected to a consumer (VolumeGradientRenderingFilter,
 * the metric), it is brought up to date by the consumer's update. Both
 * outputs are always produced whole.
 *
 * Throws on a null, empty or non-finite CT, a mask that does not match the
 * CT, an empty mask, and a threshold that keeps no voxel.
 *
 * \ingroup SpineRegVolumeGradient
 */
class SpineRegVolumeGradient_EXPORT GradientVolumeFilter
  : public ImageToImageFilter<spinereg::CTImageType, GradientVolume::GradientImageType>
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(GradientVolumeFilter);

  using Self = GradientVolumeFilter;
  using Superclass = ImageToImageFilter<spinereg::CTImageType, GradientVolume::GradientImageType>;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;
  itkNewMacro(Self);
  itkTypeMacro(GradientVolumeFilter, ImageToImageFilter);

  using InputImageType = spinereg::CTImageType;
  using OutputImageType = GradientVolume::GradientImageType;
  using MaskImageType = spinereg::LabelImageType;

  /** How the magnitude threshold is chosen. */
  enum class ThresholdModeEnum
  {
    /** ThresholdValue is a magnitude in 1/mm^2. */
    Absolute,
    /** ThresholdValue in (0,1] times the largest eligible magnitude. */
    FractionOfMaximum,
    /** Keep about ThresholdValue (0,1] of the eligible voxels (largest first). */
    FractionOfVoxels
  };

  /** Lower end of the HU window (values below are raised to it). */
  itkSetMacro(WindowMinimum, double);
  itkGetConstMacro(WindowMinimum, double);
  /** Upper end of the HU window (values above are lowered to it). */
  itkSetMacro(WindowMaximum, double);
  itkGetConstMacro(WindowMaximum, double);
  /** Attenuation of water (1/mm). */
  itkSetMacro(MuWater, double);
  itkGetConstMacro(MuWater, double);
  /** Threshold rule and value (see ThresholdModeEnum). */
  itkSetEnumMacro(ThresholdMode, ThresholdModeEnum);
  itkGetEnumMacro(ThresholdMode, ThresholdModeEnum);
  itkSetMacro(ThresholdValue, double);
  itkGetConstMacro(ThresholdValue, double);
  /** Optional mask (label map on the CT grid, an optional pipeline input:
   * a reader's output need not be updated); null means the whole volume. */
  itkSetInputMacro(MaskImage, MaskImageType);
  itkGetInputMacro(MaskImage, MaskImageType);
  /** Label of the mask to keep; 0 keeps every non-zero label. */
  itkSetMacro(MaskLabel, int);
  itkGetConstMacro(MaskLabel, int);
  /** Box dilation of the mask in voxels (so the outer bone edge is kept). */
  itkSetMacro(MaskDilationRadius, unsigned int);
  itkGetConstMacro(MaskDilationRadius, unsigned int);
  /** Subtract mu at WindowMinimum (see step 2). */
  itkSetMacro(AttenuationRelativeToWindow, bool);
  itkGetConstMacro(AttenuationRelativeToWindow, bool);
  itkBooleanMacro(AttenuationRelativeToWindow);
  /** Keep the windowed attenuation image in the bundle (needed by VRT). */
  itkSetMacro(KeepAttenuationImage, bool);
  itkGetConstMacro(KeepAttenuationImage, bool);
  itkBooleanMacro(KeepAttenuationImage);
  /** Edge of the empty-block cells (voxels). */
  itkSetMacro(OctreeBaseBlockSize, unsigned int);
  itkGetConstMacro(OctreeBaseBlockSize, unsigned int);
  /** Also build the occupied cells' gradient bricks (GradientOctree::HasBricks):
   * VGR's fast path reads them instead of the dense gradient; they take about
   * twice the occupied cells' share of the dense gradient, which VGC, NVGC and
   * VRT never read. On by default. */
  itkSetMacro(BuildBricks, bool);
  itkGetConstMacro(BuildBricks, bool);
  itkBooleanMacro(BuildBricks);

  /** The bundle, output 1 (filled by the filter's update; the same object
   * across updates). */
  GradientVolume *
  GetGradientVolume()
  {
    return static_cast<GradientVolume *>(this->ProcessObject::GetOutput(1));
  }
  const GradientVolume *
  GetGradientVolume() const
  {
    return static_cast<const GradientVolume *>(this->ProcessObject::GetOutput(1));
  }

  /** Output 0: the gradient image; output 1: the GradientVolume. */
  using Superclass::MakeOutput;
  ProcessObject::DataObjectPointer
  MakeOutput(ProcessObject::DataObjectPointerArraySizeType idx) override;

protected:
  GradientVolumeFilter();
  ~GradientVolumeFilter() override = default;

  void
  GenerateInputRequestedRegion() override;
  void
  EnlargeOutputRequestedRegion(DataObject * output) override;
  /** The mask's grid against the CT's (after the readers have read their
   * headers; the superclass's exact check is replaced by this one). */
  void
  VerifyInputInformation() ITKv5_CONST override;
  /** Checks, the windowed attenuation and the dilated mask. */
  void
  BeforeThreadedGenerateData() override;
  /** The Sobel gradient of the output voxels in the region. */
  void
  DynamicThreadedGenerateData(const OutputImageRegionType & outputRegionForThread) override;
  /** The threshold (a pass over the whole gradient), the voxel list and the cells. */
  void
  AfterThreadedGenerateData() override;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  double            m_WindowMinimum{ -1000.0 };
  double            m_WindowMaximum{ 3000.0 };
  double            m_MuWater{ 0.02 };
  ThresholdModeEnum m_ThresholdMode{ ThresholdModeEnum::FractionOfVoxels };
  double            m_ThresholdValue{ 0.03 };
  int               m_MaskLabel{ 0 };
  unsigned int      m_MaskDilationRadius{ 2 };
  bool              m_KeepAttenuationImage{ true };
  bool              m_AttenuationRelativeToWindow{ true };
  unsigned int      m_OctreeBaseBlockSize{ 4 };
  bool              m_BuildBricks{ true };
  // Between BeforeThreadedGenerateData and AfterThreadedGenerateData: the
  // windowed attenuation, the eligible voxels (empty: all) and the
  // index-to-physical gradient matrix (direction / (32 spacing)).
  GradientVolume::AttenuationImageType::Pointer m_Attenuation;
  std::vector<std::uint8_t>                     m_Eligible;
  double                                        m_IndexToPhysicalGradient[3][3]{};
};

} // namespace itk

#endif
