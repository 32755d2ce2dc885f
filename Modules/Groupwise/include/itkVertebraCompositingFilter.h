/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkVertebraCompositingFilter_h
#define itkVertebraCompositingFilter_h

#include "SpineRegGroupwiseExport.h"
#include "itkImageToImageFilter.h"
#include "itkMultiThreaderBase.h"
#include "itkSpineRegTypes.h"
#include "itkVertebraRigidParameterization.h"

#include <functional>
#include <memory>
#include <vector>

namespace itk
{
/** \class VertebraCompositingFilter
 * \brief Recomposes a CT from per-vertebra rigidly moved sub-volumes, on an
 * output (ultrasound) grid (Gill 2009, section 3.2).
 *
 * Input 0: the CT in HU; LabelImage: its vertebra labels (same grid). For
 * every block of the VertebraRigidParameterization the CT is cut to the box
 * of that vertebra's label (its bounding box grown by BoxMarginMM), and in the
 * box the voxels of every OTHER vertebra's label are replaced by the fill
 * value (so a sub-volume carries its own bone and the soft tissue around it,
 * never a neighbour's bone). The sub-volumes are made once, cropped, in
 * Prepare().
 *
 * At every output voxel x, each block b with T_b(x) inside its box gives the
 * trilinear (edge-clamped) sample of its sub-volume at T_b(x) (T_b: output
 * world -> CT, p_ct = T_b(p_world)); the output is the maximum of these
 * samples; voxels no box reaches (gaps) get the fill value. The overlap flag
 * of a voxel is 1 if T_b(x) lies inside the CT for at least one block
 * (without a background; with one, see below).
 *
 * Soft-tissue background (SetBackgroundTransform, off by default): the
 * anatomy around the spine (skin, fat, muscle) does not move with the
 * vertebrae, so with a background transform T_0 (e.g. the rigid
 * registration's pose) every output voxel starts from the CT sampled at
 * T_0(x) with every labelled voxel replaced by the soft tissue around the
 * vertebrae (InpaintBackground, the default; with a tissue shell, the
 * shell's voxels too) or by the fill value, and each
 * block contributes only its own vertebra's labelled voxels (its other box
 * voxels are transparent), by the same voxel-wise maximum. Without it the
 * soft tissue in each box moves with its vertebra and, at the true
 * per-vertebra poses, creates interfaces the ultrasound does not have.
 * With a background, the overlap flag of a voxel is 1 where T_0(x) lies
 * inside the CT, or where a block's own vertebra wins the maximum (its bone
 * moved beyond the background's coverage): the voxels with CT data. Voxels
 * that a moved block maps into the CT but that get only the fill do not
 * count, so the voxels LC2 is computed over change with the block poses
 * only where bone moves (where the ultrasound's field of view reaches beyond
 * the CT, as the phantom's sweep does, counting them made LC2 fall as L2 and
 * L4 rotated towards their true poses on the curved case).
 *
 * The fill value is a soft-tissue HU: FillValue, or (AutomaticFillValue, the
 * default) the median CT value of the unlabelled voxels of the boxes with HU
 * in [-300, 300] (FillValue if there is none).
 *
 * Composite() is the raw-buffer engine behind GenerateData() and the
 * groupwise metric: it writes the HU (and overlap flags) of the output grid
 * only where a caller's row ranges ask for them, row by row in parallel, with
 * a precomputed index-to-index affine map per block and the exact interval
 * of each row that meets each box, so no full-size intermediate image is
 * made per vertebra. Composite() is const and thread-safe once prepared.
 *
 * Honours origin, spacing and direction of the CT and of the output grid.
 * \ingroup SpineRegGroupwise
 */
class SpineRegGroupwise_EXPORT VertebraCompositingFilter
  : public ImageToImageFilter<spinereg::CTImageType, spinereg::CTImageType>
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(VertebraCompositingFilter);

  using Self = VertebraCompositingFilter;
  using Superclass = ImageToImageFilter<spinereg::CTImageType, spinereg::CTImageType>;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;

  itkNewMacro(Self);
  itkTypeMacro(VertebraCompositingFilter, ImageToImageFilter);

  using CTImageType = spinereg::CTImageType;
  using LabelImageType = spinereg::LabelImageType;
  using OverlapImageType = Image<unsigned char, 3>;
  using RigidTransformType = spinereg::RigidTransformType;
  /** Row-range callback: for grid row `row` = i1 + n1 i2, the voxels [lo, hi) along axis 0 to compute. */
  using RowRangeFunctionType = std::function<void(SizeValueType row, int & lo, int & hi)>;

  /** The CT in HU (input 0). */
  void
  SetCT(const CTImageType * ct)
  {
    this->SetInput(ct);
  }
  /** Vertebra labels on the CT grid. */
  itkSetInputMacro(LabelImage, LabelImageType);
  itkGetInputMacro(LabelImage, LabelImageType);

  /** The blocks (labels and world -> CT transforms); read at every Composite/Update. */
  itkSetObjectMacro(Parameterization, VertebraRigidParameterization);
  itkGetModifiableObjectMacro(Parameterization, VertebraRigidParameterization);

  /** Output grid (size, origin, spacing, direction). */
  void
  SetOutputGrid(const ImageBase<3>::SizeType &      size,
                const ImageBase<3>::PointType &     origin,
                const ImageBase<3>::SpacingType &   spacing,
                const ImageBase<3>::DirectionType & direction);
  /** The output grid of an image's largest possible region. */
  void
  SetOutputGridFromImage(const ImageBase<3> * reference);

  /** Box margin around each vertebra's label bounding box (mm, default 3). */
  itkSetMacro(BoxMarginMM, double);
  itkGetConstMacro(BoxMarginMM, double);
  /** Soft-tissue fill (HU) for gaps and masked neighbour bone (default 20). */
  itkSetMacro(FillValue, double);
  itkGetConstMacro(FillValue, double);
  /** Use the median soft tissue of the boxes as the fill value (default on). */
  itkSetMacro(AutomaticFillValue, bool);
  itkGetConstMacro(AutomaticFillValue, bool);
  itkBooleanMacro(AutomaticFillValue);
  /** Soft-tissue background pose (world -> CT), or null (none, the default);
   * see the class description. Read at every Composite; Prepare() again after
   * switching it on or off. Prepare() samples the background once on the
   * output grid (it does not move with the blocks; this halved a groupwise
   * evaluation's time on the full phantom), and Composite() uses that copy
   * while the transform maps the grid as it did then, else samples afresh. */
  void
  SetBackgroundTransform(const RigidTransformType * t)
  {
    if (t != m_BackgroundTransform.GetPointer())
    {
      m_BackgroundTransform = t;
      m_Prepared = false;
      this->Modified();
    }
  }
  const RigidTransformType *
  GetBackgroundTransform() const
  {
    return m_BackgroundTransform.GetPointer();
  }
  /** Background mode: the vertebrae's voxels of the background take the
   * soft tissue around them (onion-peel inpainting: layer by layer from the
   * outside in, each voxel the mean of its already known 6-neighbours; true,
   * the default) instead of the fill value (false). A vertebra moved off its
   * background place then leaves the tissue around it there, as the soft
   * tissue that does not move with the vertebrae shows in the ultrasound,
   * not a fill-valued silhouette of itself: at the curved phantom's true
   * poses the silhouette of L2 and L4 (fill 37 HU in fat of -100 HU) made
   * interfaces the ultrasound does not have. With a tissue shell the
   * background inpaints the shell as well (every unlabelled voxel within
   * TissueShellMM of any vertebra, by 6-neighbour steps): what the blocks
   * carry is not also left behind at the background pose. That includes the
   * bone's partial-volume rim that a tight label map leaves outside the
   * label (on the development cases' CT the first voxel outside a label has
   * a median of 123 HU, against 24 HU three voxels out), which would
   * otherwise stay at the rigid pose as a faint outline of each vertebra and
   * pull the vertebra back to it. Prepare() again after a change. */
  /** With a background: each block also carries the unlabelled voxels within
   * this distance (mm) of its own vertebra (the ligaments and muscle
   * attached to the bone, which move with it), not only its labelled voxels
   * (0, the default); with InpaintBackground the background inpaints them. */
  itkSetMacro(TissueShellMM, double);
  itkGetConstMacro(TissueShellMM, double);
  itkSetMacro(InpaintBackground, bool);
  itkGetConstMacro(InpaintBackground, bool);
  itkBooleanMacro(InpaintBackground);
  /** The fill value in use (after Prepare). */
  itkGetConstMacro(EffectiveFillValue, double);

  /** Checks the inputs and cuts the sub-volumes; throws on bad input (no
   * CT/labels, mismatched grids, a block label absent from the label map,
   * an empty or degenerate output grid). */
  void
  Prepare();
  /** True after a successful Prepare() (and until an input changes). */
  bool
  IsPrepared() const
  {
    return m_Prepared;
  }

  /** The engine: composes the blocks' current transforms onto the output grid.
   * \param transforms world -> CT per block, in block order (one per sub-volume)
   * \param hu receives the HU per output voxel (ITK buffer order), written only in the row ranges
   * \param overlap receives the overlap flags (same layout), or null
   * \param rowRange which voxels of each row to compute; empty = every voxel
   * \param threader threads to use; null = the global default */
  void
  Composite(const std::vector<const RigidTransformType *> & transforms,
            float *                                         hu,
            unsigned char *                                 overlap,
            const RowRangeFunctionType &                    rowRange,
            MultiThreaderBase *                             threader) const;

  /** Composite() with one block left out: what the others make (with a
   * background transform only; throws without). */
  void
  CompositeWithout(unsigned                                        excluded,
                   const std::vector<const RigidTransformType *> & transforms,
                   float *                                         hu,
                   unsigned char *                                 overlap,
                   const RowRangeFunctionType &                    rowRange,
                   MultiThreaderBase *                             threader) const;
  /** Adds one block to what CompositeWithout() made without it, in place: hu
   * and overlap are then Composite()'s of every block, bit for bit (with a
   * background the voxel-wise maximum and the overlap where a block's bone
   * wins it do not depend on the blocks' order; throws without one).
   * \param block the block to add
   * \param transforms every block's, as for Composite() (only transforms[block] moves the block)
   * \param changed receives the box {lo0, lo1, lo2, hi0, hi1, hi2} (voxel
   * indices, half-open) outside which hu and overlap are unchanged (all 0
   * when the block reaches no voxel) */
  void
  AddBlock(unsigned                                        block,
           const std::vector<const RigidTransformType *> & transforms,
           float *                                         hu,
           unsigned char *                                 overlap,
           const RowRangeFunctionType &                    rowRange,
           MultiThreaderBase *                             threader,
           long                                            changed[6]) const;

  /** The overlap flags of the last Update() (1 = CT data; see the class description). */
  OverlapImageType::Pointer
  GetOverlapImage() const
  {
    return m_OverlapImage;
  }

protected:
  VertebraCompositingFilter();
  ~VertebraCompositingFilter() override = default;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;
  void
  GenerateOutputInformation() override;
  void
  GenerateInputRequestedRegion() override;
  void
  EnlargeOutputRequestedRegion(DataObject * output) override;
  /** Prepare(), the overlap image and the blocks' transforms. */
  void
  BeforeThreadedGenerateData() override;
  /** Composite() of the region's voxels (each output voxel is independent). */
  void
  DynamicThreadedGenerateData(const OutputImageRegionType & outputRegionForThread) override;

private:
  /** Computes voxels [lo, hi) of output row `row` (index i1 + n1 i2). */
  using RowFunctionType = std::function<void(SizeValueType row, int lo, int hi)>;
  /** Which blocks a composite takes: all (the default), all but Excluded,
   * or Only that one added to the rows as they are (recording per row the
   * voxels [ReachedLo, ReachedHi) it reached, when those are non-null). */
  struct BlockSelection
  {
    long  Excluded{ -1 };
    long  Only{ -1 };
    int * ReachedLo{ nullptr };
    int * ReachedHi{ nullptr };
  };
  /** Composite()'s body; runRows calls its argument for each row (and voxel
   * range) to compute, on whatever threads it chooses. */
  void
  CompositeRows(const std::vector<const RigidTransformType *> &      transforms,
                float *                                              hu,
                unsigned char *                                      overlap,
                const BlockSelection &                               selection,
                const std::function<void(const RowFunctionType &)> & runRows) const;
  /** Throws unless `block` is one of `blocks` and there is a background (CompositeWithout, AddBlock). */
  void
  CheckOneBlockSelection(unsigned block, size_t blocks, const char * what) const;
  /** CompositeRows on the row ranges, the rows split over the threader's threads. */
  void
  CompositeInParallel(const std::vector<const RigidTransformType *> & transforms,
                      float *                                         hu,
                      unsigned char *                                 overlap,
                      const RowRangeFunctionType &                    rowRange,
                      MultiThreaderBase *                             threader,
                      const BlockSelection &                          selection) const;

  struct SubVolume
  {
    int                Label{ 0 };
    long               Lower[3]{ 0, 0, 0 }; // CT index of the box's first voxel
    long               Size[3]{ 0, 0, 0 };
    std::vector<float> Data;
    /** Background mode: per interpolation cell (by its lowest corner), 1 if
     * any corner is the vertebra's; the others are skipped (they sample
     * transparent voxels only, which lose every maximum). */
    std::vector<unsigned char> Opaque;
  };
  /** The background sampled on the whole output grid at Prepare() (it does
   * not move while the blocks do): HU (or the fill) and overlap per voxel,
   * with the grid-to-CT-index map it was sampled through. */
  struct BackgroundOnGrid
  {
    double                     Map[12];
    std::vector<float>         HU;
    std::vector<unsigned char> Overlap;
  };

  /** Output grid index -> CT continuous index of a world -> CT transform:
   * c = map[0..2] + M (i0, i1, i2), M = map[3..11] row-major. */
  void
  GridToCTIndexMap(const RigidTransformType * t, double * map) const;
  /** The background through `map` on output row (i1, i2), voxels [lo, hi):
   * HU (the fill where the map leaves the CT) and, if ov is non-null, overlap. */
  void
  SampleBackgroundRow(const double * map, long i1, long i2, long lo, long hi, float * h, unsigned char * ov) const;

  ImageBase<3>::SizeType      m_OutputSize{ { 0, 0, 0 } };
  ImageBase<3>::PointType     m_OutputOrigin;
  ImageBase<3>::SpacingType   m_OutputSpacing;
  ImageBase<3>::DirectionType m_OutputDirection;
  double                      m_BoxMarginMM{ 3.0 };
  double                      m_FillValue{ 20.0 };
  bool                        m_AutomaticFillValue{ true };
  bool                        m_InpaintBackground{ true };
  double                      m_TissueShellMM{ 0.0 };
  double                      m_EffectiveFillValue{ 20.0 };

  VertebraRigidParameterization::Pointer m_Parameterization;
  RigidTransformType::ConstPointer       m_BackgroundTransform;

  // Prepared state.
  bool                                          m_Prepared{ false };
  ModifiedTimeType                              m_PreparedTime{ 0 };
  std::shared_ptr<const std::vector<SubVolume>> m_SubVolumes;
  std::shared_ptr<const SubVolume>              m_Background;       // whole CT, labels filled (background mode)
  std::shared_ptr<const BackgroundOnGrid>       m_BackgroundOnGrid; // background mode
  std::vector<int>                              m_BlockToSubVolume;
  double                                        m_CTIndexToPhysical[9];
  double                                        m_CTPhysicalToIndex[9];
  double                                        m_CTOrigin[3];
  long                                          m_CTSize[3]{ 0, 0, 0 };
  double                                        m_GridIndexToPhysical[9];
  OverlapImageType::Pointer                     m_OverlapImage;
  std::vector<const RigidTransformType *>       m_Transforms; // during an update
};
} // namespace itk

#endif
