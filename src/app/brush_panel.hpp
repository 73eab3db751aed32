// The brush dock: the parameters of the next stroke (or of the selected stroke, which then
// changes as they are edited), as in the paper's interface (length, root and
// tip colour, density, flatness) plus thickness, randomness, clumping, curl and how much colour
// comes from the photo; the brush radius; presets (a few shipped in resources/presets, and the
// artist's own, saved as JSON).
#pragma once

#include <QWidget>

#include "pelt/document.hpp"
#include "pelt/parameters.hpp"

class QComboBox;
class QDoubleSpinBox;
class QGridLayout;
class QGroupBox;
class QPushButton;
class QSlider;
class QToolButton;

namespace pelt::app {

class PaintSession;
enum class CanvasTool;  // hair_canvas.hpp

// A brush preset: a name, a radius and the hair parameters.
struct BrushPreset {
    QString name;
    float radius = 16.0f;
    HairParams params;
};
// Reads a preset file's JSON (throws pelt::InputError naming `source` and the bad field).
BrushPreset parse_preset(const QByteArray& json, const QString& source);
QByteArray preset_json(const BrushPreset& preset);

class BrushPanel : public QWidget {
    Q_OBJECT
public:
    explicit BrushPanel(PaintSession* session, QWidget* parent = nullptr);
    // Shows the session's brush (after a document opened, a preset, [ and ]).
    void refresh();
    // The canvas's tool (a matte, holdout, map or depth brush, a smart box, the stroke picker, the
    // eyedropper; None: the session's grow, comb or erase): the dock names it and shows only the
    // controls that tool uses.
    void setCanvasTool(CanvasTool tool, bool eyedropper);
    void applyPreset(const BrushPreset& preset);
    QComboBox* presets() const { return presets_; }

private:
    struct Row {
        QSlider* slider = nullptr;
        QDoubleSpinBox* box = nullptr;
        float HairParams::*field = nullptr;
        double min = 0, max = 1;  // the slider's range (the box's too)
    };
    // A slider and a number box for one row of pelt::hair_parameters().
    void addRow(QGridLayout* grid, const Param<HairParams>& param);
    QDoubleSpinBox* addFraction(QGridLayout* grid, const QString& name, const QString& label, const QString& tip);
    void pickColour(bool tip);
    HairParams shown() const;  // the selected stroke's parameters, or the brush's
    void setShown(const HairParams& params, const QString& what);
    void savePreset();
    void loadPresets();
    // Which controls a tool uses: each widget of the dock belongs to one part.
    enum Part : unsigned { Radius = 1, Smoothing = 2, Direction = 4, Hair = 8, MapValue = 16, Tilt = 32, Colours = 64 };
    void tagRow(QGridLayout* grid, int row, Part part);  // the widgets of a grid row
    unsigned shownParts() const;

    PaintSession* session_;
    std::vector<Row> rows_;
    QDoubleSpinBox* radius_ = nullptr;
    QDoubleSpinBox* smoothing_ = nullptr;
    QComboBox* direction_ = nullptr;
    QDoubleSpinBox* mapValue_ = nullptr;
    QPushButton* rootColour_ = nullptr;
    QPushButton* tipColour_ = nullptr;
    QComboBox* presets_ = nullptr;
    QGroupBox* box_ = nullptr;
    std::vector<BrushPreset> presetList_;
    std::vector<std::pair<Part, QWidget*>> parts_;
    QWidget* moreBox_ = nullptr;  // the Hair part's folded rows, open when moreButton_ is checked
    QToolButton* moreButton_ = nullptr;
    int canvasTool_ = 0;  // CanvasTool::None
    bool eyedropper_ = false;
    bool quiet_ = false;
};

}  // namespace pelt::app
